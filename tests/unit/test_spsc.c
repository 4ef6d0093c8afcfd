#include "test_common.h"

#include "plumb/spsc.h"

static plumb_spsc q;

static void fifo_full_empty_wrap(void **st)
{
    (void)st;
    plumb_spsc_init(&q);
    plumb_record r = {0}, o;
    assert_int_equal(plumb_spsc_pop(&q, &o), -1);
    uint32_t next_out = 0, next_in = 0;
    for (int round = 0; round < 5; round++) {
        for (uint32_t i = 0; i < PLUMB_SPSC_CAPACITY; i++) {
            r.seq = next_in++;
            assert_int_equal(plumb_spsc_push(&q, &r), 0);
        }
        r.seq = 9999;
        assert_int_equal(plumb_spsc_push(&q, &r), -1); /* full: refused, nothing overwritten */
        for (uint32_t i = 0; i < PLUMB_SPSC_CAPACITY; i++) {
            assert_int_equal(plumb_spsc_pop(&q, &o), 0);
            assert_int_equal(o.seq, next_out++);
        }
        assert_int_equal(plumb_spsc_pop(&q, &o), -1);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {cmocka_unit_test(fifo_full_empty_wrap)};
    return cmocka_run_group_tests(tests, NULL, NULL);
}
