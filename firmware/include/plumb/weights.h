/*
 * plumb: the stored image of trained ADALINE weights (issue 10).
 *
 * What a calibration leaves behind: the 3 x K weights of one ADALINE
 * variant together with the design they belong to, so that a board can
 * load them at boot and refuse them when its design differs. The image is
 * a byte string with an explicit little-endian layout (no struct dump: the
 * same image is read by the board, the simulator and the Python tools),
 * sealed by a CRC-32:
 *
 *   offset size  field
 *   0      4     magic        PLUMB_WEIGHTS_MAGIC ("PLWT")
 *   4      2     format       PLUMB_WEIGHTS_FORMAT (1)
 *   6      2     header bytes PLUMB_WEIGHTS_HEADER_BYTES (112)
 *   8      4     total bytes  header + 12 K + 4
 *   12     1     variant      2 adaline (float32 weights), 5 adaline-q31 (int32)
 *   13     1     equilibrium  0 stable, 1 unstable
 *   14     1     flags        bit 0: the stopping rule was met (trained)
 *   15     1     0
 *   16     4     window       K (1 .. PLUMB_MAX_WINDOW)
 *   20     4     version      the weights version (the caller's counter)
 *   24     4     updates      NLMS updates that produced them
 *   28     4     hold         the stopping rule's hold, samples
 *   32     8     dt_s         \
 *   40     8     omega_rad_s   | the design (binary64)
 *   48     8     xi_per_s      |
 *   56     8     t0_s          |  (kept, never compared)
 *   64     8     lsb_rad       |  (compared for adaline-q31 only)
 *   72     8     sigma0        | training parameters
 *   80     8     mu            |  (kept, never compared)
 *   88     8     eps           |
 *   96     8     tol          /
 *   104    3     shift[3]     adaline-q31 exponents (w = coef 2^-shift), 0 for float
 *   107    5     0
 *   112    12 K  weights      l_r | l_u | l_v, K each: float32 bits or int32
 *   end-4  4     crc          CRC-32 (IEEE 802.3 / zlib) of every byte before it
 *
 * The checksum telemetry reports is that CRC (plumb_weights_meta.crc);
 * the version is whatever the caller numbers its trainings with (the node:
 * the loaded image's version + 1 on every save).
 *
 * Validation refuses, and then writes nothing anywhere: a wrong length
 * (truncated, trailing bytes), magic, format or header size; a CRC
 * mismatch (corruption); a field out of range even with a right CRC (a
 * writer's bug: variant, window, the adaline config as
 * plumb_adaline_config_validate checks it, lsb_rad, shift, reserved bytes
 * not zero); a float weight that is not finite, an int32 weight outside the
 * training clamp [-2^b, 2^b - 1], b = min(31, 39 - ceil(log2 K)) (the
 * bound that keeps adaline-q31's dot products exact). Decoding against a
 * wanted design also refuses another design: another variant, window,
 * dt, omega, xi or equilibrium (compared bit for bit), and for adaline-q31
 * another lsb_rad or other shifts.
 *
 * No allocation, no global state; usable from the main loop only (it
 * reads 12 K bytes: not for the sample path).
 */
#ifndef PLUMB_WEIGHTS_H
#define PLUMB_WEIGHTS_H

#include <stdint.h>

#include "plumb/adaline.h"

#ifdef __cplusplus
extern "C" {
#endif

#define PLUMB_WEIGHTS_MAGIC 0x54574C50u /* "PLWT" little-endian */
#define PLUMB_WEIGHTS_FORMAT 1u
#define PLUMB_WEIGHTS_HEADER_BYTES 112u
/** Image bytes for a window of K. */
#define PLUMB_WEIGHTS_BYTES(k) (PLUMB_WEIGHTS_HEADER_BYTES + 12u * (uint32_t)(k) + 4u)
/** The largest image this build makes or takes. */
#define PLUMB_WEIGHTS_MAX_BYTES PLUMB_WEIGHTS_BYTES(PLUMB_MAX_WINDOW)

/** Variants: the estimator ids of app.h (PLUMB_ESTIMATOR_ADALINE, _ADALINE_Q31). */
#define PLUMB_WEIGHTS_F32 2u
#define PLUMB_WEIGHTS_Q31 5u

typedef enum {
    PLUMB_WEIGHTS_OK = 0,
    PLUMB_WEIGHTS_E_NULL = -1,   /**< a required pointer is NULL */
    PLUMB_WEIGHTS_E_SIZE = -2,   /**< truncated, trailing bytes, or the buffer is too small */
    PLUMB_WEIGHTS_E_MAGIC = -3,  /**< not a weights image */
    PLUMB_WEIGHTS_E_FORMAT = -4, /**< another format version or header size */
    PLUMB_WEIGHTS_E_CRC = -5,    /**< corrupted: the CRC does not match */
    PLUMB_WEIGHTS_E_FIELD = -6,  /**< a header field out of range */
    PLUMB_WEIGHTS_E_VALUE = -7,  /**< a weight not finite, or outside the q31 clamp */
    PLUMB_WEIGHTS_E_DESIGN = -8  /**< made for another design than the one wanted */
} plumb_weights_result;

/** Words for a result ("ok", "corrupted (CRC)", ...). */
const char *plumb_weights_result_str(int r);

/** What an image says besides the weights. */
typedef struct {
    uint8_t variant;          /**< PLUMB_WEIGHTS_F32 or PLUMB_WEIGHTS_Q31 */
    uint8_t trained;          /**< the stopping rule was met */
    uint32_t version;         /**< weights version (caller's counter) */
    uint32_t updates;         /**< NLMS updates since the design */
    plumb_adaline_config cfg; /**< the design (model, window) and training parameters */
    double lsb_rad;           /**< rad per code (the q31 weights are in codes) */
    uint8_t shift[3];         /**< adaline-q31 exponents; 0 for float */
    uint32_t crc;             /**< output of encode / validate: the image's CRC-32 */
} plumb_weights_meta;

/** CRC-32 (IEEE 802.3, zlib's crc32): `crc` the running value, 0 to start. */
uint32_t plumb_weights_crc32(uint32_t crc, const void *data, uint32_t len);

/** Bytes of the image for window K, 0 when K is 0 or above PLUMB_MAX_WINDOW. */
uint32_t plumb_weights_size(uint32_t window);

/**
 * Write the image of `m` (variant, cfg, lsb_rad, shift, version, updates,
 * trained) and the 3 K weights `w` (float[3K] or int32_t[3K], l_r | l_u |
 * l_v) to `buf` (`cap` bytes); *len = its size, m->crc = its CRC. Refused
 * (nothing written, m unchanged) when a field or a weight would not
 * validate, or cap is too small.
 */
int plumb_weights_encode(plumb_weights_meta *m, const void *w, uint8_t *buf, uint32_t cap,
                         uint32_t *len);

/** Check an image of `len` bytes; on PLUMB_WEIGHTS_OK fill *meta (if not
 *  NULL), else write nothing. */
int plumb_weights_validate(const uint8_t *img, uint32_t len, plumb_weights_meta *meta);

/** 1 when a and b are the same design: variant, window, dt, omega, xi,
 *  equilibrium bit for bit; for adaline-q31 also lsb_rad and shift. */
int plumb_weights_same_design(const plumb_weights_meta *a, const plumb_weights_meta *b);

/**
 * Validate, compare with `want` (NULL: any design), then copy the 3 K
 * weights to `w` (room for `n` float / int32 words: n >= 3 K) and the
 * header to *meta (may be NULL). A refusal writes nothing.
 */
int plumb_weights_decode(const uint8_t *img, uint32_t len, const plumb_weights_meta *want,
                         plumb_weights_meta *meta, void *w, uint32_t n);

#ifdef __cplusplus
}
#endif

#endif /* PLUMB_WEIGHTS_H */
