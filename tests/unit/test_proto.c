/*
 * The generated C codec against the shared vectors encoded by cantools:
 * pack the values and compare the bytes, unpack the bytes and compare the
 * values, for every vector in tests/vectors/can_frames.txt (every message,
 * every STATUS page, extreme and random values).
 * With an argument FILE, also writes "NAME HEX" for each C encoding, which
 * tools/tests/test_protocol.py decodes with cantools.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "gen/plumb_can_table.h"

static const char *out_path;

static const pt_message *find(const char *name)
{
    for (unsigned i = 0; i < PT_MESSAGE_COUNT; i++)
        if (!strcmp(PT_MESSAGES[i].name, name)) return &PT_MESSAGES[i];
    return NULL;
}

static const pt_field *field(const pt_message *m, const char *name)
{
    for (const pt_field *f = m->fields; f->name != NULL; f++)
        if (!strcmp(f->name, name)) return f;
    return NULL;
}

static void set_field(void *base, const pt_field *f, const char *v)
{
    unsigned char *p = (unsigned char *)base + f->offset;
    const long long i = strtoll(v, NULL, 10);
    switch (f->type) {
    case PT_U8: *(uint8_t *)p = (uint8_t)i; break;
    case PT_U16: *(uint16_t *)p = (uint16_t)i; break;
    case PT_U32: *(uint32_t *)p = (uint32_t)strtoull(v, NULL, 10); break;
    case PT_I8: *(int8_t *)p = (int8_t)i; break;
    case PT_I16: *(int16_t *)p = (int16_t)i; break;
    case PT_I32: *(int32_t *)p = (int32_t)i; break;
    case PT_F32: *(float *)p = strtof(v, NULL); break;
    }
}

static int field_equals(const void *base, const pt_field *f, const char *v)
{
    const unsigned char *p = (const unsigned char *)base + f->offset;
    switch (f->type) {
    case PT_U8: return *(const uint8_t *)p == (uint8_t)strtoll(v, NULL, 10);
    case PT_U16: return *(const uint16_t *)p == (uint16_t)strtoll(v, NULL, 10);
    case PT_U32: return *(const uint32_t *)p == (uint32_t)strtoull(v, NULL, 10);
    case PT_I8: return *(const int8_t *)p == (int8_t)strtoll(v, NULL, 10);
    case PT_I16: return *(const int16_t *)p == (int16_t)strtoll(v, NULL, 10);
    case PT_I32: return *(const int32_t *)p == (int32_t)strtoll(v, NULL, 10);
    case PT_F32: {
        const float want = strtof(v, NULL);
        return memcmp(p, &want, sizeof want) == 0; /* bit for bit */
    }
    }
    return 0;
}

static void every_vector_both_ways(void **st)
{
    (void)st;
    FILE *in = fopen(PLUMB_VECTORS_DIR "/can_frames.txt", "r");
    assert_non_null(in);
    FILE *out = out_path ? fopen(out_path, "w") : NULL;
    if (out_path) assert_non_null(out);
    char line[1024];
    unsigned count = 0, seen[PT_MESSAGE_COUNT] = {0};
    while (fgets(line, sizeof line, in)) {
        if (line[0] == '#' || line[0] == '\n') continue;
        line[strcspn(line, "\n")] = '\0';
        char *save = NULL;
        const char *name = strtok_r(line, " ", &save);
        const unsigned id = (unsigned)strtoul(strtok_r(NULL, " ", &save), NULL, 16);
        const unsigned dlc = (unsigned)strtoul(strtok_r(NULL, " ", &save), NULL, 10);
        const char *hex = strtok_r(NULL, " ", &save);
        const pt_message *m = find(name);
        if (m == NULL) fail_msg("vector for unknown message %s", name);
        seen[m - PT_MESSAGES]++;
        assert_int_equal(m->frame_id, id);
        assert_int_equal(m->length, dlc);
        uint8_t want[8] = {0}, got[8] = {0};
        for (unsigned i = 0; i < dlc; i++) {
            unsigned b;
            assert_int_equal(sscanf(hex + 2 * i, "%2x", &b), 1);
            want[i] = (uint8_t)b;
        }
        unsigned char msg[256] = {0}, back[256] = {0};
        assert_true(m->size <= sizeof msg);
        char *assign[32];
        int na = 0;
        for (char *tok; (tok = strtok_r(NULL, " ", &save)) != NULL && na < 32;) assign[na++] = tok;
        for (int i = 0; i < na; i++) {
            char *eq = strchr(assign[i], '=');
            assert_non_null(eq);
            *eq = '\0';
            const pt_field *f = field(m, assign[i]);
            if (f == NULL) fail_msg("%s has no field %s", name, assign[i]);
            set_field(msg, f, eq + 1);
            *eq = '=';
        }
        /* C encodes: the same bytes as cantools */
        assert_int_equal(m->pack(got, msg, sizeof got), (int)dlc);
        if (memcmp(got, want, dlc) != 0) fail_msg("%s: C packed other bytes than cantools (%s)", name, hex);
        if (out) {
            fprintf(out, "%s", name);
            fputc(' ', out);
            for (unsigned i = 0; i < dlc; i++) fprintf(out, "%02x", got[i]);
            fputc('\n', out);
        }
        /* C decodes cantools' bytes: the same values */
        assert_int_equal(m->unpack(back, want, dlc), 0);
        for (int i = 0; i < na; i++) {
            char *eq = strchr(assign[i], '=');
            *eq = '\0';
            if (!field_equals(back, field(m, assign[i]), eq + 1))
                fail_msg("%s: unpacked %s differs from %s", name, assign[i], eq + 1);
            *eq = '=';
        }
        /* a short frame is refused */
        assert_true(m->unpack(back, want, dlc - 1u) < 0);
        count++;
    }
    fclose(in);
    if (out) fclose(out);
    for (unsigned i = 0; i < PT_MESSAGE_COUNT; i++)
        if (seen[i] == 0) fail_msg("no vector for %s", PT_MESSAGES[i].name);
    assert_true(count >= 6u * PT_MESSAGE_COUNT);
}

int main(int argc, char **argv)
{
    out_path = argc > 1 ? argv[1] : NULL;
    const struct CMUnitTest tests[] = {cmocka_unit_test(every_vector_both_ways)};
    return cmocka_run_group_tests(tests, NULL, NULL);
}
