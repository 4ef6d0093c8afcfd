/*
 * Test helpers for the suites that drive a node on the Linux HAL
 * (tests/unit/test_node.c, tests/regression/): drain what it sent, send a
 * command and run main-loop passes until its RESPONSE, and write a saved
 * configuration as the store would hold it. Include after cmocka.
 */
#ifndef PLUMB_TEST_NODE_TEST_H
#define PLUMB_TEST_NODE_TEST_H

#include <stddef.h>
#include <stdio.h>
#include <string.h>

#include "hal_linux.h"
#include "plumb/gen/plumb_can.h"
#include "plumb/node.h"

static inline void plumb_test_drain(void)
{
    hal_can_frame f;
    while (hal_linux_can_take(&f)) {}
}

/* Send a command with sequence number `seq`, run main-loop passes (no
 * sample meanwhile, STATUS and HEARTBEAT not due) until its RESPONSE,
 * drain the rest; returns the RESPONSE (its cmd_seq checked). */
static inline struct plumb_can_response_t plumb_test_cmd(plumb_node *n, uint8_t seq, uint8_t op,
                                                         uint8_t index, float value)
{
    const struct plumb_can_command_t c = {.cmd_seq = seq, .opcode = op, .index = index, .value = value};
    plumb_can_frame in = {.id = plumb_proto_id(PLUMB_ID_COMMAND, n->node)}, out;
    in.dlc = (uint8_t)plumb_can_command_pack(in.data, &c, 8);
    if (plumb_node_on_frame(n, &in, &out) == 0) {
        int got = 0;
        for (unsigned polls = 0; !got; polls++) {
            assert_true(polls < 1000000u);
            n->next_status_ms = n->next_heartbeat_ms = 0x7FFFFFFFu; /* not due */
            plumb_node_poll(n, 0);
            hal_can_frame f;
            while (!got && hal_linux_can_take(&f))
                if (f.id == plumb_proto_id(PLUMB_ID_RESPONSE, n->node)) {
                    out = f;
                    got = 1;
                }
        }
    }
    plumb_test_drain();
    struct plumb_can_response_t r;
    assert_int_equal(plumb_can_response_unpack(&r, out.data, out.dlc), 0);
    assert_int_equal(r.cmd_seq, seq);
    return r;
}

/* The saved-configuration layout of node.c (magic, count, the parameters,
 * FNV-1a of everything before the sum), written to `path`. */
static inline void plumb_test_write_stored(const char *path, const plumb_params *p)
{
    struct {
        uint32_t magic, count;
        double v[PLUMB_P_COUNT];
        uint32_t sum;
    } c;
    memset(&c, 0, sizeof c);
    c.magic = 0x424d4c50u;
    c.count = PLUMB_P_COUNT;
    memcpy(c.v, p->v, sizeof c.v);
    const uint8_t *b = (const uint8_t *)&c;
    uint32_t h = 2166136261u;
    for (size_t i = 0; i < offsetof(__typeof__(c), sum); i++) h = (h ^ b[i]) * 16777619u;
    c.sum = h;
    FILE *f = fopen(path, "wb");
    assert_non_null(f);
    assert_int_equal(fwrite(&c, sizeof c, 1, f), 1);
    assert_int_equal(fclose(f), 0);
}

#endif /* PLUMB_TEST_NODE_TEST_H */
