/*
 * Test helper (issue 11, docs/security.md): the UNLOCK frame, and opening a
 * node's maintenance mode with its own key, for the tests that send the
 * privileged commands (tests/unit/test_node.c, tests/regression/,
 * tests/fuzz/). The key travels in the COMMAND frame's index byte (bits
 * 32..39) and its four value bytes (bits 0..31, little-endian), as bytes.
 */
#ifndef PLUMB_TEST_NODE_UNLOCK_H
#define PLUMB_TEST_NODE_UNLOCK_H

#include "plumb/gen/plumb_can.h"
#include "plumb/node.h"

static inline plumb_can_frame plumb_test_unlock_frame(const plumb_node *n, uint8_t seq,
                                                      uint64_t key)
{
    plumb_can_frame f = {.id = plumb_proto_id(PLUMB_ID_COMMAND, n->node), .dlc = 8};
    f.data[0] = seq;
    f.data[1] = PLUMB_OP_UNLOCK;
    f.data[2] = (uint8_t)(key >> 32);
    for (int i = 0; i < 4; i++) f.data[4 + i] = (uint8_t)(key >> (8 * i));
    return f;
}

/* UNLOCK with the node's own key: the RESPONSE result (PLUMB_RESULT_OK), or
 * -1 when no answer came at once. */
static inline int plumb_test_unlock(plumb_node *n)
{
    plumb_can_frame in = plumb_test_unlock_frame(n, 0xE1, n->sec.key), out;
    if (!plumb_node_on_frame(n, &in, &out)) return -1;
    struct plumb_can_response_t r;
    if (plumb_can_response_unpack(&r, out.data, out.dlc) != 0) return -1;
    return r.result;
}

#endif /* PLUMB_TEST_NODE_UNLOCK_H */
