/*
 * Two-slot configuration store over a flash device (target independent,
 * compiled for the board and for the host tests).
 *
 * Medium: two erase sectors of a NOR flash, one record per slot; one store
 * per stored object (on the board, flash_layout.h: the configuration in
 * sectors 1 and 2, 16 KiB each at 0x08004000 and 0x08008000; the trained
 * ADALINE weights in sectors 10 and 11, 128 KiB each at 0x080C0000 and
 * 0x080E0000). Record layout, in 32-bit little-endian words from the start of
 * the slot:
 *
 *   word 0        magic    STORE_MAGIC ("PLCF")
 *   word 1        version  the caller's layout version (store_config.version)
 *   word 2        sequence incremented by every save, wrapping (serial
 *                          number arithmetic: a is newer than b when
 *                          (int32_t)(a - b) > 0)
 *   word 3        length   payload bytes (<= store_config.max_payload)
 *   words 4..     payload  ceil(length / 4) words, the last one padded
 *                          with zero bytes
 *   then          crc      CRC-32 (IEEE 802.3: reflected 0x04C11DB7, init
 *                          and final xor 0xFFFFFFFF) over the header and
 *                          padded payload bytes
 *   then          commit   STORE_COMMIT (0x00000000), programmed LAST
 *
 * A record is valid when magic, version, length (<= max_payload, record
 * fits the slot), CRC and commit word are all right. Load takes the valid
 * record with the newest sequence. A save erases the slot that does NOT hold
 * the newest valid record, programs header, payload and CRC, reads them
 * back, and only then programs the commit word and reads it back: until
 * the commit word is completely programmed (every bit cleared, which a
 * torn program cannot do by accident) the previous record stays the newest
 * valid one. A power cut at any point therefore leaves either the new set
 * (commit complete) or the previous good set, never a mix.
 *
 * Non-blocking: store_save_start() copies the payload and returns;
 * store_poll(), called from the main loop, does at most
 * store_config.ops_per_poll device calls (an operation start, a status
 * poll, or one read of at most STORE_READ_CHUNK bytes; a device call is
 * one word program, at most 100 us on the F4, or a sector erase) and
 * returns STORE_PENDING until it
 * answers STORE_OK or STORE_ERROR. Device error flags (program, erase,
 * write protection, alignment, sequence, operation errors) end the save
 * with STORE_ERROR; the previous record is then still the newest valid
 * one. The device may complete an operation within the start call (the
 * STM32F4 backend does, waiting in RAM) or later (the flash model).
 *
 * No dynamic allocation: the caller provides the payload copy buffer.
 */
#ifndef PLUMB_STORE_H
#define PLUMB_STORE_H

#include <stdint.h>

#define STORE_MAGIC 0x46434C50u  /* "PLCF" little-endian */
#define STORE_COMMIT 0x00000000u /* every bit programmed: erased flash reads 0xFFFFFFFF */
#define STORE_HEADER_WORDS 4u
#define STORE_TRAILER_WORDS 2u   /* crc, commit */
#define STORE_READ_CHUNK 64u     /* bytes per device read (verify, scan) */

/* Device status bits (store_flash_ops.status); the STM32F4 FLASH_SR bit
 * positions, so the F4 backend passes SR through. */
#define STORE_DEV_EOP (1u << 0)    /* end of operation (ignored) */
#define STORE_DEV_OPERR (1u << 1)  /* operation error */
#define STORE_DEV_WRPERR (1u << 4) /* write protection */
#define STORE_DEV_PGAERR (1u << 5) /* programming alignment */
#define STORE_DEV_PGPERR (1u << 6) /* programming parallelism (access size) */
#define STORE_DEV_PGSERR (1u << 7) /* programming sequence (incl. 0 -> 1 over a programmed bit) */
#define STORE_DEV_BSY ((uint32_t)1u << 16) /* operation in progress */
#define STORE_DEV_ERRORS                                                                      \
    (STORE_DEV_OPERR | STORE_DEV_WRPERR | STORE_DEV_PGAERR | STORE_DEV_PGPERR |              \
     STORE_DEV_PGSERR)
#define STORE_DEV_OFF ((uint32_t)1u << 31) /* not a F4 bit: the device does not answer (model: power off) */

/**
 * The flash device. Addresses are device byte addresses (the slot bases
 * plus offsets). Every call returns at once; an operation's completion and
 * errors are seen through status().
 */
typedef struct {
    /** Start erasing the sector that begins at `addr`: 0, or -1 refused
     *  (then status() carries the reason). */
    int (*erase_start)(void *dev, uint32_t addr);
    /** Start programming one 32-bit word at `addr` (4-aligned): 0 or -1. */
    int (*program_start)(void *dev, uint32_t addr, uint32_t word);
    /** STORE_DEV_BSY while an operation runs; once it has ended, the error
     *  flags it raised, which this call also clears (read and clear). */
    uint32_t (*status)(void *dev);
    /** Read `len` bytes at `addr` (not while busy): 0 or -1. */
    int (*read)(void *dev, uint32_t addr, void *buf, uint32_t len);
} store_flash_ops;

typedef struct {
    const store_flash_ops *ops;
    void *dev;
    uint32_t slot_addr[2];   /**< device address of each slot's sector */
    uint32_t slot_size;      /**< bytes per slot (the sector size) */
    uint32_t version;        /**< caller's payload layout version, stored and checked */
    uint32_t max_payload;    /**< bytes; the copy buffer holds ceil(max_payload / 4) words */
    uint32_t *buf;           /**< payload copy buffer, ceil(max_payload / 4) words */
    uint32_t ops_per_poll;   /**< device calls per store_poll (>= 2) */
    uint32_t max_busy_polls; /**< store_poll calls one operation may stay busy: then STORE_ERROR */
} store_config;

typedef enum { STORE_OK = 0, STORE_PENDING = 1, STORE_ERROR = -1 } store_result;

/** Why the last save or load failed (store.last_error). */
typedef enum {
    STORE_E_NONE = 0,
    STORE_E_DEVICE = 1,    /**< the device raised error flags (store.last_flags) */
    STORE_E_VERIFY = 2,    /**< read back differs from what was programmed */
    STORE_E_TIMEOUT = 3,   /**< an operation stayed busy for max_busy_polls polls */
    STORE_E_BUSY = 4,      /**< a save is already running */
    STORE_E_TOO_LARGE = 5, /**< longer than max_payload or the slot */
    STORE_E_EMPTY = 6,     /**< no valid record */
    STORE_E_READ = 7,      /**< the device refused a read */
    STORE_E_CONFIG = 8     /**< bad store_config */
} store_error;

typedef struct {
    store_config cfg;
    /* the newest valid record, from store_open / the last good save */
    int8_t newest;         /**< slot 0 or 1, -1 none */
    uint32_t newest_seq;
    uint32_t newest_len;
    /* the running save */
    uint8_t state;         /**< internal state machine */
    uint8_t target;        /**< slot being written */
    uint32_t seq, len;     /**< new record's sequence and payload bytes */
    uint32_t crc;          /**< new record's CRC */
    uint32_t body_words;   /**< header + payload + crc words */
    uint32_t idx;          /**< next word to program / verify */
    uint32_t busy_polls;   /**< polls the current operation has been busy */
    /* diagnostics (counted since store_open) */
    uint8_t last_error;    /**< store_error */
    uint32_t last_flags;   /**< device flags of the last STORE_E_DEVICE */
    uint32_t saves_ok, saves_failed;
    uint32_t erases;       /**< sector erases started (wear: 10k cycles per sector) */
} store;

/** CRC-32 (IEEE 802.3, as zlib's crc32): `crc` is the running value, start with 0. */
uint32_t store_crc32(uint32_t crc, const void *data, uint32_t len);

/** Bind to the device and find the newest valid record (reads both slots;
 *  bounded by two slot sizes). 0, or -1 on a bad configuration. */
int store_open(store *s, const store_config *cfg);

/** Begin a save of `len` bytes (copied; `data` may be cfg.buf itself, filled
 *  in place by the caller: then nothing is copied): 0, or -1 (busy, too large). */
int store_save_start(store *s, const void *data, uint32_t len);

/** Advance the running save by at most cfg.ops_per_poll device calls:
 *  STORE_PENDING, STORE_OK (written and verified: now the newest) or
 *  STORE_ERROR (the previous record is kept). STORE_OK when idle. */
store_result store_poll(store *s);

/** 1 while a save runs. */
int store_busy(const store *s);

/** Rescan both slots and copy the newest valid record's payload (at most
 *  `cap` bytes) to `buf`: its length in bytes, or -1 (none, or a save is
 *  running: last_error says which). */
int32_t store_load(store *s, void *buf, uint32_t cap);

/** Words of a record with `len` payload bytes (header to commit). */
uint32_t store_record_words(uint32_t len);

#endif /* PLUMB_STORE_H */
