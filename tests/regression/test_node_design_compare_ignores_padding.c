/*
 * Issue 11, the static analysis gates (clang-tidy
 * bugprone-suspicious-memory-comparison, MISRA C:2012 21.16): the node
 * compared the design its weights belong to with memcmp.
 *
 * How it showed: plumb_node_design (firmware/include/plumb/node.h) has
 * padding after its two uint8_t members (the uint32_t window is aligned
 * to 4 bytes). node.c's same_design compared whole structures with
 * memcmp, padding included, and C does not say what a structure's padding
 * holds after an assignment or a return by value: two designs equal in
 * every member could compare different. The node then took the running
 * weights for another design's: STATUS page 18 reported weights_state
 * none and version 0 for the image that was loaded, TRAIN_START forgot
 * the version the training started from, and SAVE_WEIGHTS dropped the
 * image's trained flag.
 *
 * The fix (firmware/src/node.c): same_design compares member by member,
 * the doubles bit for bit (as plumb_weights_same_design and app.c's
 * same_model do: -0 != +0), never the padding.
 *
 * The property checked, through the node's public behaviour: a node whose
 * record of the weights (plumb_node.weights.design) names the running
 * ADALINE design, equal member by member but with every padding byte 0xFF
 * (memset before the members were filled in), reports the loaded image in
 * STATUS (page 18: state loaded, its version; page 19: its CRC), and
 * TRAIN_START keeps its version. With the memcmp comparison it reports
 * state none, version 0, CRC 0, and TRAIN_START sets the version to 0.
 * The same record with zero padding (what the node writes itself) is the
 * control: it passes with either comparison.
 */
#include "test_common.h"

#include <stddef.h>
#include <string.h>

#include "hal_linux.h"
#include "node_unlock.h"
#include "plumb/gen/plumb_can.h"
#include "plumb/node.h"

#define DT 1e-3
#define NODE 3u
#define VERSION 7u
#define CRC 0x12345678u

static plumb_app app;
static plumb_node node;

/* ---- frames the node sends: STATUS pages 18 and 19, RESPONSEs ----------- */
static struct plumb_can_status_t page18, page19;
static int have18, have19;
static struct plumb_can_response_t last_resp;
static int n_resp;

static int capture(const hal_can_frame *f)
{
    if (f->id == PLUMB_ID_STATUS + NODE && f->dlc == 8u && f->data[0] == 18u) {
        assert_int_equal(plumb_can_status_unpack(&page18, f->data, f->dlc), 0);
        have18 = 1;
    }
    if (f->id == PLUMB_ID_STATUS + NODE && f->dlc == 8u && f->data[0] == 19u) {
        assert_int_equal(plumb_can_status_unpack(&page19, f->data, f->dlc), 0);
        have19 = 1;
    }
    if (f->id == PLUMB_ID_RESPONSE + NODE) {
        assert_int_equal(plumb_can_response_unpack(&last_resp, f->data, f->dlc), 0);
        n_resp++;
    }
    return 0;
}

/* A node running the float ADALINE (nothing stored: the least-squares start). */
static void start_node(void)
{
    hal_linux_weights_path(NULL);
    hal_linux_config_path(NULL);
    hal_linux_can_set_sender(capture);
    plumb_params p;
    plumb_params_default(&p);
    p.v[PLUMB_P_ESTIMATOR] = PLUMB_ESTIMATOR_ADALINE;
    p.v[PLUMB_P_OMEGA_HZ] = 2.0;
    assert_int_equal(plumb_node_init(&node, &app, &p, DT, NODE), PLUMB_OK);
    node.design_budget = UINT32_MAX;
    assert_int_equal(app.cfg.estimator, PLUMB_ESTIMATOR_ADALINE);
}

/* The running ADALINE's design, member by member, in *d whose every other
 * byte (the padding) is `fill`. */
static void running_design(plumb_node_design *d, int fill)
{
    const plumb_app_config *c = &app.cfg;
    memset(d, fill, sizeof *d);
    d->id = (uint8_t)c->estimator;
    d->eq = (uint8_t)c->adaline.model.equilibrium;
    d->window = c->adaline.window;
    d->dt_s = c->adaline.model.dt_s;
    d->omega_rad_s = c->adaline.model.omega_rad_s;
    d->xi_per_s = c->adaline.model.xi_per_s;
    d->lsb_rad = 0.0; /* the float ADALINE: no lsb in its design */
}

/* The node's record: the image VERSION (CRC) is loaded, for design `d`
 * (copied byte for byte, its padding with it). */
static void record_loaded(const plumb_node_design *d)
{
    node.weights.state = PLUMB_WSTATE_LOADED;
    node.weights.version = VERSION;
    node.weights.crc = CRC;
    node.weights.stored_version = VERSION;
    memcpy(&node.weights.design, d, sizeof *d);
}

/* Main-loop passes until STATUS pages 18 and 19 were sent. */
static void status_pages(void)
{
    have18 = have19 = 0;
    for (unsigned i = 0; i <= 2u * PLUMB_NODE_STATUS_PAGES && !(have18 && have19); i++) {
        node.next_status_ms = 0;
        plumb_node_poll(&node, 1000u);
    }
    assert_true(have18 && have19);
}

static void the_designs_differ_only_in_padding(void **st)
{
    (void)st;
    start_node();
    plumb_node_design zero, ones;
    running_design(&zero, 0x00);
    running_design(&ones, 0xFF);
    /* there is padding, and these two differ there (and only there) */
    assert_true(offsetof(plumb_node_design, window) > offsetof(plumb_node_design, eq) + 1u);
    assert_true(memcmp(&zero, &ones, sizeof zero) != 0);
    assert_memory_equal(&zero, &ones, offsetof(plumb_node_design, eq) + 1u);
    assert_memory_equal((const uint8_t *)&zero + offsetof(plumb_node_design, window),
                        (const uint8_t *)&ones + offsetof(plumb_node_design, window),
                        sizeof zero - offsetof(plumb_node_design, window));
    hal_linux_can_set_sender(NULL);
}

static void status_reports_the_loaded_weights_whatever_the_padding(void **st)
{
    (void)st;
    for (int fill = 0x00; fill <= 0xFF; fill += 0xFF) { /* 0x00: the control */
        start_node();
        plumb_node_design d;
        running_design(&d, fill);
        record_loaded(&d);
        status_pages();
        if (page18.weights_state != PLUMB_WSTATE_LOADED || page18.weights_version != VERSION ||
            page19.weights_crc != CRC)
            fail_msg("padding 0x%02X: STATUS reports weights state %u, version %u, crc 0x%08X "
                     "(the loaded image: state %u, version %u, crc 0x%08X)",
                     (unsigned)fill, page18.weights_state, page18.weights_version,
                     page19.weights_crc, PLUMB_WSTATE_LOADED, VERSION, CRC);
        hal_linux_can_set_sender(NULL);
    }
}

static void train_start_keeps_the_version_whatever_the_padding(void **st)
{
    (void)st;
    for (int fill = 0x00; fill <= 0xFF; fill += 0xFF) { /* 0x00: the control */
        start_node();
        plumb_node_design d;
        running_design(&d, fill);
        record_loaded(&d);
        assert_int_equal(plumb_test_unlock(&node), PLUMB_RESULT_OK);
        const struct plumb_can_command_t c = {.cmd_seq = 9,
                                              .opcode = PLUMB_OP_TRAIN_START,
                                              .index = 0,
                                              .value = (float)PLUMB_TRAIN_MODE_BUS};
        plumb_can_frame f = {.id = plumb_proto_id(PLUMB_ID_COMMAND, NODE)};
        f.dlc = (uint8_t)plumb_can_command_pack(f.data, &c, sizeof f.data);
        n_resp = 0;
        plumb_node_route(&node, &f);
        assert_int_equal(n_resp, 1);
        assert_int_equal(last_resp.result, PLUMB_RESULT_OK);
        status_pages();
        assert_int_equal(page18.weights_state, PLUMB_WSTATE_TRAINED);
        if (page18.weights_version != VERSION || page19.weights_crc != CRC)
            fail_msg("padding 0x%02X: after TRAIN_START the weights are version %u, crc 0x%08X "
                     "(trained from version %u, crc 0x%08X)",
                     (unsigned)fill, page18.weights_version, page19.weights_crc, VERSION, CRC);
        (void)plumb_app_train_abort(&app);
        hal_linux_can_set_sender(NULL);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(the_designs_differ_only_in_padding),
        cmocka_unit_test(status_reports_the_loaded_weights_whatever_the_padding),
        cmocka_unit_test(train_start_keeps_the_version_whatever_the_padding),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
