// Dynem.cs — C# binding of libdynem (the C ABI of include/dynem/*.h) for Unity and any
// .NET / Mono host. P/Invoke only: no UnityEngine reference outside `#if UNITY_5_3_OR_NEWER`,
// so plain Mono compiles it (`mcs -unsafe`; tests/test_csharp_binding.c does, and runs it).
//
// Layout rules (checked by tests/test_csharp_binding.c against C's sizeof / offsetof):
// - every struct is blittable and [StructLayout(LayoutKind.Sequential)], named after its C
//   type without the `dynem_` prefix in PascalCase (dynem_colour_frame → ColourFrame), with
//   the C field names as they are, so the C headers' comments apply verbatim;
// - C arrays of numbers are `fixed` buffers (2-D arrays flattened row-major: sh[256][3] →
//   sh[768]); arrays of pointers are one IntPtr per element (planes[3] → planes_0 … 2);
//   pointers, function pointers and void* are IntPtr; C enums are int-sized C# enums.
// Zero-initialise (`new ColourFrame()`) and set struct_size = Marshal.SizeOf, as in C.
//
// Lifetimes: Context and Session are SafeHandles (Dispose or the finaliser destroys them);
// a Session holds a reference on its Context, so the context outlives its sessions, and
// UnityPlugin.SetSession holds one on its session until it is replaced or detached.
// Failures throw DynemException with dynem_last_error()'s text, except where a method
// returns a bool for "no data yet" (Session.TryGetLighting).
using System;
using System.Runtime.InteropServices;
using System.Text;
using Microsoft.Win32.SafeHandles;
#if UNITY_5_3_OR_NEWER
using UnityEngine;
#endif

namespace Dynem
{
    // ---- dynem.h ------------------------------------------------------------------------

    public enum Status : int
    {
        Ok = 0, InvalidArgument, OutOfMemory, Io, Format, Unsupported, State, NoData, Overflow, Gl, Internal
    }

    public enum LogLevel : int { Debug = 0, Info, Warn, Error }

    // void (*)(dynem_log_level, const char*, void*); pass Marshal.GetFunctionPointerForDelegate
    // of a delegate you keep alive (IL2CPP: a static method with [MonoPInvokeCallback]).
    [UnmanagedFunctionPointer(CallingConvention.Cdecl)]
    public delegate void LogCallback(LogLevel level, IntPtr utf8Message, IntPtr userData);

    [StructLayout(LayoutKind.Sequential)]
    public struct Logger
    {
        public IntPtr func;
        public IntPtr user_data;
        public LogLevel min_level;
    }

    [StructLayout(LayoutKind.Sequential)]
    public struct ContextDesc
    {
        public uint struct_size;
        public Logger logger;
    }

    [StructLayout(LayoutKind.Sequential)]
    public unsafe struct Intrinsics
    {
        public float fx, fy, cx, cy;
        public int distortion_count;
        public fixed float distortion[5];
    }

    [StructLayout(LayoutKind.Sequential)]
    public unsafe struct Camera
    {
        public int width, height;
        public Intrinsics intrinsics;
        public fixed float pose[16]; // camera → world, column-major, OpenCV camera axes
    }

    [StructLayout(LayoutKind.Sequential)]
    public unsafe struct ColourCorrection
    {
        public fixed float matrix[12];
        public fixed float inverse[12];
    }

    // ---- acquire.h ----------------------------------------------------------------------

    public enum ColourModel : int { Default = 0, Linear3x3, Affine, None, Diagonal }
    public enum EmSplat : int { Default = 0, Points, Triangles }
    public enum MseGate : int { Default = 0, Absolute, Relative }
    public enum ShUnseen : int { Default = 0, Zero, Scale, Hemisphere, Latitude }
    public enum PixelFormat : int { NV21 = 1, RGBA8, YUV420 }
    public enum DepthFormat : int { UInt16 = 1, Float32, AndroidDepth16 }
    public enum ConfidenceFormat : int { None = 0, UInt8, Levels }

    public enum FrameOutcome : int
    {
        Accepted = 0, MseRejected, NoColour, Empty, PoseJump, BadlyExposed, Singular
    }

    [StructLayout(LayoutKind.Sequential)]
    public unsafe struct AcquirerDesc
    {
        public uint struct_size;
        public int depth_width, depth_height;
        public int em_width, em_height;
        public float confidence_threshold;
        public float exposure_low, exposure_high;
        public float flatness_chi2;
        public float depth_noise_a, depth_noise_b;
        public float pair_depth_diff;
        public float removal_distance;
        public float trusted_radius;
        public float mse_threshold;
        public ColourModel colour_model;
        public int min_pairs;
        public float min_exposed_fraction;
        public float max_colour_dt;
        public float max_pose_jump;
        public int colour_buffer;
        public fixed float origin[3];
        public EmSplat em_splat;
        public MseGate mse_gate;
        public float mse_gate_factor;
    }

    [StructLayout(LayoutKind.Sequential)]
    public struct DepthFrame
    {
        public uint struct_size;
        public IntPtr points;        // point_count × (x, y, z, confidence) floats
        public uint point_count;
        public Camera camera;
        public double timestamp;
    }

    [StructLayout(LayoutKind.Sequential)]
    public unsafe struct ColourFrame
    {
        public uint struct_size;
        public PixelFormat format;
        public Camera camera;
        public IntPtr planes_0, planes_1, planes_2; // C: planes[3]
        public fixed int strides[3];
        public int chroma_pixel_stride;
        public double timestamp;
    }

    [StructLayout(LayoutKind.Sequential)]
    public struct DepthImage
    {
        public uint struct_size;
        public DepthFormat format;
        public float units_per_metre;
        public Camera camera;
        public IntPtr depth;
        public int depth_stride;
        public ConfidenceFormat confidence_format;
        public IntPtr confidence;
        public int confidence_stride;
        public double timestamp;
    }

    [StructLayout(LayoutKind.Sequential)]
    public unsafe struct FrameStats
    {
        public uint struct_size;
        public uint index;
        public double timestamp, colour_timestamp;
        public uint points, placed, reliable, filled, pairs;
        public float mse;
        public int accepted;
        public FrameOutcome outcome;
        public uint em_pixels_changed;
        public ColourCorrection correction;
        public fixed double stage_ms[6]; // DYNEM_ACQUIRE_STAGE_COUNT
    }

    // ---- sh.h, engine.h -------------------------------------------------------------------

    public enum ShWindowKind : int { None = 0, Lanczos, Hann, Auto }

    [StructLayout(LayoutKind.Sequential)]
    public unsafe struct EngineLighting
    {
        public fixed float unity_sh[27];          // [3][9]: SphericalHarmonicsL2 sh[channel, i]
        public fixed float unity_shader[28];      // [7][4]: unity_SHAr … unity_SHC
        public int has_main_light;
        public fixed float main_light_direction[3];
        public fixed float unity_light_forward[3];
        public fixed float main_light_colour[3];
        public fixed float arcore_colour_correction[4];
        public fixed float arcore_sh[27];
        public fixed float webxr_sh[27];
    }

    // ---- session.h ----------------------------------------------------------------------

    [StructLayout(LayoutKind.Sequential)]
    public unsafe struct SessionDesc
    {
        public uint struct_size;
        public AcquirerDesc acquirer;
        public int bands;
        public double band_tolerance;
        public ShWindowKind window;
        public double window_width;
        public int synchronous;
        public int queue_depth;
        public int sh_level;                     // 0 = DYNEM_SH_LEVEL_DEFAULT (exact), 4 = DYNEM_SH_LEVEL_FAST
        public TranslateOperator translate_operator; // how SetObjectPosition translates the EM
        public double translate_period;          // temporary translation: s of depth time between copies; 0 = 0.5
        public fixed float up[3];                // world up in the poses' frame; 0,0,0 = +Y
        public ShUnseen unseen;                  // what lights directions never observed; 0 = default
    }

    public enum TranslateOperator : int { Reproject = 0, Gardner }
    public enum ObjectMove : int { Temporary = 0, Permanent }

    [StructLayout(LayoutKind.Sequential)]
    public unsafe struct SessionLighting
    {
        public const int MaxCoeffs = 256;        // DYNEM_SH_MAX_COEFFS
        public const int StageCount = 7;         // DYNEM_SESSION_STAGE_COUNT
        public uint struct_size;
        public ulong version;
        public uint frame_index;
        public double timestamp;
        public int bands;
        public int shade_bands;
        public fixed float sh[768];              // [256][3] radiance, first bands² used
        public ColourCorrection correction;
        public double covered_solid_angle;
        public EngineLighting engine;
        public FrameStats stats;
        public fixed double stage_ms[7];
        public fixed float lighting_origin[3];  // the point the lighting is for
        public fixed float em_origin[3];
        public int translated;                   // 1 while a temporary translation lights the object
        public fixed float world_to_lighting[9]; // row-major: world direction -> the SH's gravity-aligned frame
        public double coverage;                  // covered fraction of the sphere
        public ShUnseen unseen;                  // the policy that lit the unseen directions
        public ulong checksum;
    }

    [StructLayout(LayoutKind.Sequential)]
    public unsafe struct SessionStats
    {
        public uint struct_size;
        public ulong colour_pushed, depth_pushed;
        public ulong depth_processed;
        public ulong depth_accepted;
        public ulong depth_dropped;
        public ulong colour_dropped;
        public ulong failed;
        public uint queued_depth;
        public Status last_failure;
        public fixed byte last_failure_message[256]; // UTF-8, NUL-terminated

        public string LastFailureMessage
        {
            get { fixed (byte* p = last_failure_message) return Native.Utf8((IntPtr)p); }
        }
    }

    // ---- unity.h ------------------------------------------------------------------------

    public enum UnityEvent : int { Create = 0, Draw, Release }

    [StructLayout(LayoutKind.Sequential)]
    public unsafe struct UnityDraw
    {
        public uint struct_size;
        public fixed float view[16];       // Camera.worldToCameraMatrix
        public fixed float projection[16]; // GL.GetGPUProjectionMatrix(cam.projectionMatrix, ...)
        public fixed float model[16];      // baked glTF axes → Unity world (det < 0, unity.h)
        public fixed int viewport[4];
        public fixed float shadow_color[3];
        public float shadow_opacity;
    }

    // ---- the entry points -----------------------------------------------------------------

    public static unsafe class Native
    {
#if UNITY_IOS && !UNITY_EDITOR
        public const string Library = "__Internal";
#else
        public const string Library = "dynem";
#endif
        const CallingConvention C = CallingConvention.Cdecl;

        // dynem.h
        [DllImport(Library, CallingConvention = C)] public static extern uint dynem_version();
        [DllImport(Library, CallingConvention = C)] public static extern IntPtr dynem_version_string();
        [DllImport(Library, CallingConvention = C)] public static extern IntPtr dynem_status_string(Status status);
        [DllImport(Library, CallingConvention = C)] public static extern IntPtr dynem_last_error();
        [DllImport(Library, CallingConvention = C)] public static extern Status dynem_context_create(ref ContextDesc desc, out IntPtr ctx);
        [DllImport(Library, CallingConvention = C)] public static extern void dynem_context_destroy(IntPtr ctx);
        [DllImport(Library, CallingConvention = C)] public static extern void dynem_log(Context ctx, LogLevel level, byte[] utf8Message);
        // acquire.h, session.h names
        [DllImport(Library, CallingConvention = C)] public static extern IntPtr dynem_frame_outcome_string(FrameOutcome outcome);
        [DllImport(Library, CallingConvention = C)] public static extern IntPtr dynem_acquire_stage_name(int stage);
        [DllImport(Library, CallingConvention = C)] public static extern IntPtr dynem_session_stage_name(int stage);
        // session.h
        [DllImport(Library, CallingConvention = C)] public static extern Status dynem_session_create(Context ctx, ref SessionDesc desc, out IntPtr session);
        [DllImport(Library, CallingConvention = C)] public static extern void dynem_session_destroy(IntPtr session);
        [DllImport(Library, CallingConvention = C)] public static extern Status dynem_session_push_colour(Session s, ref ColourFrame frame);
        [DllImport(Library, CallingConvention = C)] public static extern Status dynem_session_push_depth(Session s, ref DepthFrame frame);
        [DllImport(Library, CallingConvention = C)] public static extern Status dynem_session_push_depth_image(Session s, ref DepthImage image);
        [DllImport(Library, CallingConvention = C)] public static extern Status dynem_session_set_origin(Session s, float* origin3);
        [DllImport(Library, CallingConvention = C)] public static extern Status dynem_session_reset(Session s);
        [DllImport(Library, CallingConvention = C)] public static extern Status dynem_session_set_object_position(Session s, float* position3, ObjectMove mode);
        [DllImport(Library, CallingConvention = C)] public static extern Status dynem_session_flush(Session s);
        [DllImport(Library, CallingConvention = C)] public static extern Status dynem_session_lighting_get(Session s, ref SessionLighting l);
        [DllImport(Library, CallingConvention = C)] public static extern Status dynem_session_stats_get(Session s, ref SessionStats stats);
        // engine.h
        [DllImport(Library, CallingConvention = C)] public static extern Status dynem_engine_lighting_from_sh(int bands, float* radiance, ColourCorrection* correction, ref EngineLighting l);
        [DllImport(Library, CallingConvention = C)] public static extern Status dynem_pose_from_opengl_camera(float* pose16, float* out16);
        // sh.h
        [DllImport(Library, CallingConvention = C)] public static extern Status dynem_sh_to_unity_l2(int bands, float* radiance, float* sh27, float* shader28);
        [DllImport(Library, CallingConvention = C)] public static extern Status dynem_pose_from_unity_camera(float* localToWorld16, float* out16);
        // unity.h (the render-event functions are for GL.IssuePluginEvent / CommandBuffer)
        [DllImport(Library, CallingConvention = C)] public static extern IntPtr dynem_unity_render_event_func();
        [DllImport(Library, CallingConvention = C)] public static extern IntPtr dynem_unity_render_event_and_data_func();
        [DllImport(Library, CallingConvention = C)] public static extern int dynem_unity_event_id(UnityEvent which);
        [DllImport(Library, CallingConvention = C)] public static extern Status dynem_unity_set_session(IntPtr session);
        [DllImport(Library, CallingConvention = C)] public static extern Status dynem_unity_set_asset_path(byte[] utf8Path);
        [DllImport(Library, CallingConvention = C)] public static extern Status dynem_unity_set_draw(ref UnityDraw d);
        [DllImport(Library, CallingConvention = C)] public static extern void dynem_unity_set_logger(IntPtr func, IntPtr userData);

        // A NUL-terminated UTF-8 string of the library (static or thread-local storage).
        public static string Utf8(IntPtr p)
        {
            if (p == IntPtr.Zero) return null;
            byte* b = (byte*)p;
            int n = 0;
            while (b[n] != 0) ++n;
            return n == 0 ? "" : Encoding.UTF8.GetString(b, n);
        }

        public static byte[] ToUtf8(string s)
        {
            return s == null ? null : Encoding.UTF8.GetBytes(s + "\0");
        }

        public static string LastError() { return Utf8(dynem_last_error()); }
        public static string StatusString(Status s) { return Utf8(dynem_status_string(s)); }
        public static string VersionString() { return Utf8(dynem_version_string()); }

        // Throws unless st is Ok; call right after the failing call (the message is per thread).
        public static void Check(Status st, string call)
        {
            if (st != Status.Ok) throw new DynemException(st, call, LastError());
        }
    }

    public sealed class DynemException : Exception
    {
        public readonly Status Status;
        public DynemException(Status status, string call, string message)
            : base(call + ": " + Native.StatusString(status) + ": " + message) { Status = status; }
    }

    // ---- handles and the thin object layer -------------------------------------------------

    public sealed class Context : SafeHandleZeroOrMinusOneIsInvalid
    {
        Context() : base(true) { }

        // logger: a native function pointer (see LogCallback) or IntPtr.Zero for none.
        public static Context Create(IntPtr logger = default(IntPtr), IntPtr userData = default(IntPtr))
        {
            var desc = new ContextDesc { struct_size = (uint)Marshal.SizeOf(typeof(ContextDesc)) };
            desc.logger.func = logger;
            desc.logger.user_data = userData;
            var ctx = new Context();
            IntPtr raw;
            Native.Check(Native.dynem_context_create(ref desc, out raw), "dynem_context_create");
            ctx.SetHandle(raw);
            return ctx;
        }

        protected override bool ReleaseHandle()
        {
            Native.dynem_context_destroy(handle);
            return true;
        }
    }

    public sealed unsafe class Session : SafeHandleZeroOrMinusOneIsInvalid
    {
        Context context;
        bool contextRef;

        Session() : base(true) { }

        public static Session Create(Context ctx, ref SessionDesc desc)
        {
            if (ctx == null) throw new ArgumentNullException("ctx");
            if (desc.struct_size == 0) desc.struct_size = (uint)Marshal.SizeOf(typeof(SessionDesc));
            var s = new Session();
            bool added = false;
            ctx.DangerousAddRef(ref added); // the context outlives the session
            IntPtr raw;
            Status st = Native.dynem_session_create(ctx, ref desc, out raw);
            if (st != Status.Ok) {
                string message = Native.LastError();
                if (added) ctx.DangerousRelease();
                throw new DynemException(st, "dynem_session_create", message);
            }
            s.context = ctx;
            s.contextRef = added;
            s.SetHandle(raw);
            return s;
        }

        public void PushColour(ref ColourFrame f)
        {
            if (f.struct_size == 0) f.struct_size = (uint)Marshal.SizeOf(typeof(ColourFrame));
            Native.Check(Native.dynem_session_push_colour(this, ref f), "dynem_session_push_colour");
        }

        public void PushDepth(ref DepthFrame f)
        {
            if (f.struct_size == 0) f.struct_size = (uint)Marshal.SizeOf(typeof(DepthFrame));
            Native.Check(Native.dynem_session_push_depth(this, ref f), "dynem_session_push_depth");
        }

        public void PushDepthImage(ref DepthImage image)
        {
            if (image.struct_size == 0) image.struct_size = (uint)Marshal.SizeOf(typeof(DepthImage));
            Native.Check(Native.dynem_session_push_depth_image(this, ref image), "dynem_session_push_depth_image");
        }

        public void SetOrigin(float x, float y, float z)
        {
            float* o = stackalloc float[3];
            o[0] = x; o[1] = y; o[2] = z;
            Native.Check(Native.dynem_session_set_origin(this, o), "dynem_session_set_origin");
        }

        // Lights the object at (x, y, z) (world, metres): Temporary keeps the EM where it is,
        // Permanent moves it there. ClearObjectPosition ends a temporary translation.
        public void SetObjectPosition(float x, float y, float z, ObjectMove mode)
        {
            float* p = stackalloc float[3];
            p[0] = x; p[1] = y; p[2] = z;
            Native.Check(Native.dynem_session_set_object_position(this, p, mode), "dynem_session_set_object_position");
        }

        public void ClearObjectPosition()
        {
            Native.Check(Native.dynem_session_set_object_position(this, null, ObjectMove.Temporary),
                         "dynem_session_set_object_position");
        }

        public void Reset() { Native.Check(Native.dynem_session_reset(this), "dynem_session_reset"); }
        public void Flush() { Native.Check(Native.dynem_session_flush(this), "dynem_session_flush"); }

        // False before the first accepted frame (and after Reset); throws on other failures.
        public bool TryGetLighting(ref SessionLighting l)
        {
            l.struct_size = (uint)Marshal.SizeOf(typeof(SessionLighting));
            Status st = Native.dynem_session_lighting_get(this, ref l);
            if (st == Status.NoData) return false;
            Native.Check(st, "dynem_session_lighting_get");
            return true;
        }

        public SessionStats GetStats()
        {
            var stats = new SessionStats { struct_size = (uint)Marshal.SizeOf(typeof(SessionStats)) };
            Native.Check(Native.dynem_session_stats_get(this, ref stats), "dynem_session_stats_get");
            return stats;
        }

        protected override bool ReleaseHandle()
        {
            Native.dynem_session_destroy(handle);
            if (contextRef) context.DangerousRelease();
            return true;
        }
    }

    public static unsafe class Engine
    {
        // Unity transform.localToWorldMatrix of the AR camera → a dynem pose (engine.h).
        public static void PoseFromUnityCamera(float[] localToWorld, float[] pose)
        {
            if (localToWorld == null || localToWorld.Length != 16 || pose == null || pose.Length != 16)
                throw new ArgumentException("16-float column-major matrices expected");
            fixed (float* i = localToWorld) fixed (float* o = pose)
                Native.Check(Native.dynem_pose_from_unity_camera(i, o), "dynem_pose_from_unity_camera");
        }

        // SessionLighting.sh (bands² × RGB radiance) → Unity SphericalHarmonicsL2 [3][9] of the
        // FULL lighting (main light included): the ambient probe of a scene without a
        // directional light. engine.unity_sh is the ambient without the main light (engine.h).
        public static void UnityL2FromSh(int bands, float* radiance, float[] sh27)
        {
            if (sh27 == null || sh27.Length != 27) throw new ArgumentException("27 floats ([3][9]) expected");
            fixed (float* o = sh27)
                Native.Check(Native.dynem_sh_to_unity_l2(bands, radiance, o, null), "dynem_sh_to_unity_l2");
        }

        // ARCore / ARKit / WebXR camera pose (OpenGL camera axes) → a dynem pose.
        public static void PoseFromOpenGLCamera(float[] glPose, float[] pose)
        {
            if (glPose == null || glPose.Length != 16 || pose == null || pose.Length != 16)
                throw new ArgumentException("16-float column-major matrices expected");
            fixed (float* i = glPose) fixed (float* o = pose)
                Native.Check(Native.dynem_pose_from_opengl_camera(i, o), "dynem_pose_from_opengl_camera");
        }
    }

    public static class UnityPlugin
    {
        public static IntPtr RenderEventFunc() { return Native.dynem_unity_render_event_func(); }
        public static IntPtr RenderEventAndDataFunc() { return Native.dynem_unity_render_event_and_data_func(); }
        public static int EventId(UnityEvent which) { return Native.dynem_unity_event_id(which); }

        static readonly object sessionLock = new object();
        static Session current; // the plugin's session, with a reference held on its handle

        // The session whose snapshot lights the plugin's draws; null detaches (returns once no
        // draw uses the old session). The plugin holds a reference on the session
        // (DangerousAddRef) until SetSession(null) or another session, so the native session
        // outlives its use on the render thread even when the Session is disposed or
        // finalised first. A closed session is refused (ObjectDisposedException).
        public static void SetSession(Session s)
        {
            lock (sessionLock) {
                bool added = false; // s == current too: set again (an unload cleared it), refs unchanged
                if (s != null) {
                    if (s.IsClosed || s.IsInvalid)
                        throw new ObjectDisposedException("Session", "UnityPlugin.SetSession: the session is closed");
                    s.DangerousAddRef(ref added);
                }
                Status st = Native.dynem_unity_set_session(added ? s.DangerousGetHandle() : IntPtr.Zero);
                if (st != Status.Ok) {
                    string message = Native.LastError();
                    if (added) s.DangerousRelease();
                    throw new DynemException(st, "dynem_unity_set_session", message);
                }
                // the plugin no longer draws with the old one (set_session has waited)
                if (current != null) current.DangerousRelease();
                current = added ? s : null;
            }
        }

        public static void SetAssetPath(string bakedGlb)
        {
            Native.Check(Native.dynem_unity_set_asset_path(Native.ToUtf8(bakedGlb)), "dynem_unity_set_asset_path");
        }

        public static void SetDraw(ref UnityDraw d)
        {
            if (d.struct_size == 0) d.struct_size = (uint)Marshal.SizeOf(typeof(UnityDraw));
            Native.Check(Native.dynem_unity_set_draw(ref d), "dynem_unity_set_draw");
        }

#if UNITY_5_3_OR_NEWER
        // Matrix4x4 ↔ column-major float[16] (m00 m10 m20 m30 m01 …, as C reads it).
        public static void ToColumnMajor(Matrix4x4 m, float[] out16)
        {
            for (int c = 0; c < 4; ++c)
                for (int r = 0; r < 4; ++r) out16[4 * c + r] = m[r, c];
        }

        public static unsafe void ToColumnMajor(Matrix4x4 m, float* out16)
        {
            for (int c = 0; c < 4; ++c)
                for (int r = 0; r < 4; ++r) out16[4 * c + r] = m[r, c];
        }

        public static Matrix4x4 FromColumnMajor(float[] m16)
        {
            var m = new Matrix4x4();
            for (int c = 0; c < 4; ++c)
                for (int r = 0; r < 4; ++r) m[r, c] = m16[4 * c + r];
            return m;
        }

        // The draw data of unity.h: a camera and an object imported by glTFast (which
        // negates x), so model = localToWorldMatrix · Scale(−1, 1, 1).
        public static unsafe UnityDraw DrawFor(UnityEngine.Camera cam, Transform gltfastObject, bool renderIntoTexture)
        {
            var d = new UnityDraw { struct_size = (uint)Marshal.SizeOf(typeof(UnityDraw)) };
            Matrix4x4 model = gltfastObject.localToWorldMatrix * Matrix4x4.Scale(new Vector3(-1, 1, 1));
            ToColumnMajor(cam.worldToCameraMatrix, d.view);
            ToColumnMajor(GL.GetGPUProjectionMatrix(cam.projectionMatrix, renderIntoTexture), d.projection);
            ToColumnMajor(model, d.model);
            return d;
        }
#endif
    }
}
