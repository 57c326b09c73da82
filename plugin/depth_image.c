/* depth_image.c — depth as AR SDKs deliver it (dynem/acquire.h, dynem_depth_image): an
 * image of depth samples (ARCore DEPTH16 / uint16, ARKit float32 metres) with an optional
 * confidence image. Checked as a whole, then the pixels the RGB-D image uses (every k-th
 * in both axes) become the points of an ordinary depth frame, in the acquirer's scratch
 * memory, which goes through dynem_acquirer_submit_depth: one processing path, so a depth
 * image and the point cloud made from the same pixels give the same EM. */
#include "acquire_internal.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#define MAX_K 16
#define MAX_FLOAT_DEPTH 1e6f /* metres; beyond it a float sample is "no measurement" */

int dynem__depth_sample_bytes(dynem_depth_format format) { return format == DYNEM_DEPTH_FLOAT32 ? 4 : 2; }

static const char* format_problem(dynem_depth_image* img, char* buf, size_t n)
{
    if (img->format != DYNEM_DEPTH_UINT16 && img->format != DYNEM_DEPTH_FLOAT32 &&
        img->format != DYNEM_DEPTH_ANDROID_DEPTH16)
        return snprintf(buf, n, "unknown depth format %d", (int)img->format), buf;
    if (img->format == DYNEM_DEPTH_UINT16) {
        if (img->units_per_metre == 0) img->units_per_metre = 1000;
        if (!(img->units_per_metre >= 1 && img->units_per_metre <= 1e6f)) /* NaN fails */
            return snprintf(buf, n, "units_per_metre %g is not a finite number in [1, 1e6] (0 = 1000)",
                            (double)img->units_per_metre),
                   buf;
    }
    const dynem_confidence_format cf = img->confidence_format;
    if (cf != DYNEM_CONFIDENCE_NONE && cf != DYNEM_CONFIDENCE_UINT8 && cf != DYNEM_CONFIDENCE_LEVELS)
        return snprintf(buf, n, "unknown confidence format %d", (int)cf), buf;
    if ((cf == DYNEM_CONFIDENCE_NONE) != (img->confidence == NULL))
        return cf == DYNEM_CONFIDENCE_NONE ? "confidence is given with DYNEM_CONFIDENCE_NONE (set confidence_format)"
                                           : "confidence is NULL but confidence_format asks for a confidence image";
    return NULL;
}

/* The k-times rule: image = k × (depth_width × depth_height), one integer k in both axes. */
static const char* size_problem(const dynem_camera* cam, int dw, int dh, int* k, char* buf, size_t n)
{
    const int w = cam->width, h = cam->height;
    *k = w > 0 && w % dw == 0 ? w / dw : 0;
    if (*k >= 1 && *k <= MAX_K && h == *k * dh) return NULL;
    return snprintf(buf, n,
                    "depth image %dx%d is not k times the acquirer's RGB-D size %dx%d for one integer k in 1..%d: "
                    "set dynem_acquirer_desc depth_width x depth_height to the image size (or a divisor of it)",
                    w, h, dw, dh, MAX_K),
           buf;
}

static const char* layout_problem(dynem_depth_image* img, char* buf, size_t n)
{
    const int w = img->camera.width;
    const int row = w * dynem__depth_sample_bytes(img->format);
    if (!img->depth) return "depth is NULL";
    if (img->depth_stride == 0) img->depth_stride = row;
    if (img->confidence && img->confidence_stride == 0) img->confidence_stride = w;
    if (img->depth_stride < row)
        return snprintf(buf, n, "depth_stride %d is smaller than a row (%d bytes)", img->depth_stride, row), buf;
    if (img->confidence && img->confidence_stride < w)
        return snprintf(buf, n, "confidence_stride %d is smaller than a row (%d bytes)", img->confidence_stride, w),
               buf;
    return NULL;
}

const char* dynem__depth_image_problem(dynem_depth_image* img, int depth_width, int depth_height, int* k, char* buf,
                                       size_t n)
{
    const char* p = format_problem(img, buf, n);
    if (!p) p = size_problem(&img->camera, depth_width, depth_height, k, buf, n);
    if (!p && img->camera.intrinsics.distortion_count != 0)
        p = "depth image intrinsics must be pinhole (distortion_count 0): AR SDKs give depth undistorted";
    if (!p) p = layout_problem(img, buf, n);
    if (p) return p;
    /* pose, intrinsics, timestamp: the depth frames' own checks */
    dynem_depth_frame as_frame = {.struct_size = sizeof as_frame, .camera = img->camera, .timestamp = img->timestamp};
    return dynem__depth_frame_problem(&as_frame, buf, n);
}

const char* dynem__acquirer_depth_image_problem(const dynem_acquirer* a, dynem_depth_image* img, int* k, char* buf,
                                                size_t n)
{
    int dw, dh;
    dynem__acquirer_depth_size(a, &dw, &dh);
    return dynem__depth_image_problem(img, dw, dh, k, buf, n);
}

/* ---------------------------------------------------------------- conversion */

/* Depth in metres of sample x of a row (0 or less, NaN: no measurement) and, for
 * ANDROID_DEPTH16, the confidence its top bits carry (else 1). Samples are read with
 * memcpy: rows need not be aligned. */
static inline float sample_depth(const dynem_depth_image* img, const uint8_t* row, int x, float* confidence)
{
    *confidence = 1;
    if (img->format == DYNEM_DEPTH_FLOAT32) {
        float z;
        memcpy(&z, row + 4 * (size_t)x, sizeof z);
        return z <= MAX_FLOAT_DEPTH ? z : 0; /* NaN, +Inf and beyond 1e6 m: none */
    }
    uint16_t raw;
    memcpy(&raw, row + 2 * (size_t)x, sizeof raw);
    if (img->format == DYNEM_DEPTH_UINT16) return raw / img->units_per_metre;
    const unsigned level = raw >> 13u; /* Android DEPTH16: 0 = 100 %, 1 = 0 %, n = (n − 1)/7 */
    *confidence = level == 0 ? 1.f : (float)(level - 1) / 7.f;
    return (raw & 0x1FFFu) / 1000.f;
}

/* Confidence from the confidence image's sample c; negative: an invalid level (> 2). */
static inline float image_confidence(dynem_confidence_format format, uint8_t c)
{
    if (format == DYNEM_CONFIDENCE_UINT8) return c / 255.f;
    return c <= 2 ? 0.5f * c : -1.f;
}

/* The image's points into pts, row by row (the order a point cloud of the same pixels
 * would have); returns their count, or -1 with *bad_x, *bad_y at the first invalid
 * confidence level. ax, ay: scratch of w and h floats for the per-column and per-row
 * factors ((k·x − cx)/fx, (k·y − cy)/fy), computed as a point cloud's conversion would
 * compute them per pixel (the same roundings: the same points). */
static int64_t image_to_points(const dynem_depth_image* img, int k, int w, int h, float* pts, float* ax, float* ay,
                               int* bad_x, int* bad_y)
{
    const dynem_intrinsics* K = &img->camera.intrinsics;
    for (int x = 0; x < w; ++x) ax[x] = ((float)(k * x) - K->cx) / K->fx;
    for (int y = 0; y < h; ++y) ay[y] = ((float)(k * y) - K->cy) / K->fy;
    int64_t count = 0;
    for (int y = 0; y < h; ++y) {
        const uint8_t* row = (const uint8_t*)img->depth + (size_t)(k * y) * img->depth_stride;
        const uint8_t* conf = img->confidence ? img->confidence + (size_t)(k * y) * img->confidence_stride : NULL;
        for (int x = 0; x < w; ++x) {
            float c, z = sample_depth(img, row, k * x, &c);
            if (conf) c = image_confidence(img->confidence_format, conf[k * x]);
            if (c < 0) return *bad_x = k * x, *bad_y = k * y, -1;
            if (!(z > 0)) continue; /* 0, negative, NaN: no measurement */
            float* p = pts + 4 * count++;
            p[0] = ax[x] * z, p[1] = ay[y] * z, p[2] = z, p[3] = c;
        }
    }
    return count;
}

static dynem_status check_image(dynem_acquirer* a, const dynem_depth_image* in, dynem_depth_image* img, int* k)
{
    const char* fn = "dynem_acquirer_submit_depth_image";
    if (!a) return dynem__fail(NULL, DYNEM_ERROR_INVALID_ARGUMENT, "%s: acquirer is NULL", fn);
    dynem_context* ctx = dynem__acquirer_context(a);
    if (!in) return dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: image is NULL", fn);
    dynem_status st = dynem__read_desc(ctx, img, sizeof *img, in, "dynem_depth_image");
    if (st != DYNEM_OK) return st;
    char buf[320];
    const char* p = dynem__acquirer_depth_image_problem(a, img, k, buf, sizeof buf);
    return p ? dynem__fail(ctx, DYNEM_ERROR_INVALID_ARGUMENT, "%s: %s", fn, p) : DYNEM_OK;
}

dynem_status dynem_acquirer_submit_depth_image(dynem_acquirer* a, const dynem_depth_image* image)
{
    const char* fn = "dynem_acquirer_submit_depth_image";
    dynem_depth_image img;
    int k;
    dynem_status st = check_image(a, image, &img, &k);
    if (st != DYNEM_OK) return st;
    int w, h;
    dynem__acquirer_depth_size(a, &w, &h);
    float* pts = dynem__acquirer_point_scratch(a);
    if (!pts) return dynem__fail(dynem__acquirer_context(a), DYNEM_ERROR_OUT_OF_MEMORY, "%s: out of memory", fn);
    float* ax = pts + 4 * (size_t)w * h;
    int bad_x = 0, bad_y = 0;
    int64_t count = image_to_points(&img, k, w, h, pts, ax, ax + w, &bad_x, &bad_y);
    if (count < 0)
        return dynem__fail(dynem__acquirer_context(a), DYNEM_ERROR_INVALID_ARGUMENT,
                           "%s: confidence level %u at pixel (%d, %d) is not 0, 1 or 2 (ARConfidenceLevel)", fn,
                           img.confidence[(size_t)bad_y * img.confidence_stride + bad_x], bad_x, bad_y);
    const dynem_intrinsics* K = &img.camera.intrinsics;
    dynem_depth_frame f = {.struct_size = sizeof f, .points = pts, .point_count = (uint32_t)count,
                           .timestamp = img.timestamp};
    f.camera = (dynem_camera){.width = w, .height = h,
                              .intrinsics = {.fx = K->fx / k, .fy = K->fy / k, .cx = K->cx / k, .cy = K->cy / k}};
    memcpy(f.camera.pose, img.camera.pose, sizeof f.camera.pose);
    return dynem_acquirer_submit_depth(a, &f);
}
