/* session-room — the whole lighting pipeline through one dynem_session: a camera turns
 * around inside a box-shaped room whose ceiling is bright (a lamp) and whose walls and
 * floor are darker; each view is pushed as a colour frame and a depth point cloud, as an
 * AR SDK would give them. The published lighting's dominant light must point up. */
#include <dynem/session.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

enum { W = 224, H = 172, VIEWS = 16 };
static const float FX = 180, FY = 180, CX = (W - 1) / 2.0f, CY = (H - 1) / 2.0f;
static const float ROOM[3] = {2.0f, 1.5f, 2.5f}; /* half sizes: x, y (floor −y, ceiling +y), z */

/* sRGB colour of the room surface hit along world direction d from the origin, and the
 * distance to it. */
static float hit_room(const float d[3], unsigned char rgb[3])
{
    float t = INFINITY;
    int axis = 0;
    for (int a = 0; a < 3; ++a) {
        float ta = d[a] != 0 ? ROOM[a] / fabsf(d[a]) : INFINITY;
        if (ta < t) t = ta, axis = a;
    }
    static const unsigned char ceiling[3] = {235, 225, 200}, floor_[3] = {70, 60, 50}, wall[3] = {120, 125, 130};
    const unsigned char* c = axis != 1 ? wall : d[1] > 0 ? ceiling : floor_;
    for (int k = 0; k < 3; ++k) rgb[k] = c[k];
    return t;
}

/* Camera → world for a view turned by yaw about world +Y and tilted up by pitch; OpenCV
 * camera axes (x right, y down, z forward), column-major. */
static void view_pose(float yaw, float pitch, float pose[16])
{
    float f[3] = {sinf(yaw) * cosf(pitch), sinf(pitch), cosf(yaw) * cosf(pitch)}; /* forward */
    float r[3] = {cosf(yaw), 0, -sinf(yaw)};                                       /* right */
    float dn[3] = {f[1] * r[2] - f[2] * r[1], f[2] * r[0] - f[0] * r[2], f[0] * r[1] - f[1] * r[0]};
    for (int k = 0; k < 3; ++k) pose[k] = r[k], pose[4 + k] = dn[k], pose[8 + k] = f[k], pose[12 + k] = 0;
    pose[3] = pose[7] = pose[11] = 0, pose[15] = 1;
}

static dynem_status push_view(dynem_session* s, int i, float* points, unsigned char* rgba)
{
    dynem_camera cam = {.width = W, .height = H, .intrinsics = {.fx = FX, .fy = FY, .cx = CX, .cy = CY}};
    view_pose(6.2831853f * i / VIEWS, 0.5f, cam.pose);
    for (int v = 0; v < H; ++v)
        for (int u = 0; u < W; ++u) {
            float x = (u - CX) / FX, y = (v - CY) / FY, d[3];
            for (int k = 0; k < 3; ++k) d[k] = cam.pose[k] * x + cam.pose[4 + k] * y + cam.pose[8 + k];
            float t = hit_room(d, &rgba[4 * (v * W + u)]); /* t along the ray with z = 1 */
            rgba[4 * (v * W + u) + 3] = 255;
            float* p = &points[4 * (v * W + u)];
            p[0] = x * t, p[1] = y * t, p[2] = t, p[3] = 1; /* camera frame, confidence 1 */
        }
    double when = i / 30.0;
    dynem_colour_frame colour = {.format = DYNEM_PIXEL_RGBA8, .camera = cam, .planes = {rgba}, .timestamp = when};
    dynem_depth_frame depth = {.points = points, .point_count = W * H, .camera = cam, .timestamp = when};
    dynem_status st = dynem_session_push_colour(s, &colour);
    return st != DYNEM_OK ? st : dynem_session_push_depth(s, &depth);
}

int main(void)
{
    dynem_context* ctx = NULL;
    dynem_session* s = NULL;
    dynem_session_desc desc = {.acquirer = {.depth_width = W, .depth_height = H, .em_width = 512, .em_height = 256},
                               .bands = 3, .queue_depth = VIEWS}; /* the worker may lag: keep every view */
    float* points = malloc(sizeof(float) * 4 * W * H);
    unsigned char* rgba = malloc(4 * W * H);
    int ok = points && rgba && dynem_context_create(NULL, &ctx) == DYNEM_OK &&
             dynem_session_create(ctx, &desc, &s) == DYNEM_OK;
    for (int i = 0; ok && i < VIEWS; ++i) ok = push_view(s, i, points, rgba) == DYNEM_OK;
    dynem_session_lighting l = {.struct_size = sizeof l};
    dynem_session_stats stats = {.struct_size = sizeof stats};
    ok = ok && dynem_session_flush(s) == DYNEM_OK && dynem_session_stats_get(s, &stats) == DYNEM_OK &&
         dynem_session_lighting_get(s, &l) == DYNEM_OK;
    if (ok) {
        printf("frames %llu accepted %llu dropped %llu\n", (unsigned long long)stats.depth_processed,
               (unsigned long long)stats.depth_accepted, (unsigned long long)stats.depth_dropped);
        printf("ambient (L00) %.4f %.4f %.4f\n", l.sh[0][0], l.sh[0][1], l.sh[0][2]);
        printf("dominant light %.3f %.3f %.3f\n", l.engine.main_light_direction[0], l.engine.main_light_direction[1],
               l.engine.main_light_direction[2]);
    } else {
        fprintf(stderr, "session-room: %s\n", dynem_last_error());
    }
    dynem_session_destroy(s);
    dynem_context_destroy(ctx);
    free(points);
    free(rgba);
    return ok ? 0 : 1;
}
