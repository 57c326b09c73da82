// BindingTest.cs — the C# side of tests/test_csharp_binding.c: compiled with
// examples/unity/Dynem.cs by `mcs -unsafe` and run under `mono`, it is a real P/Invoke
// client of the libdynem.so the C test links.
//
//   mono BindingTest.exe layout  LAYOUT                — struct sizes and field offsets only
//   mono BindingTest.exe session LAYOUT FRAMES OUTPUT  — layout, then the frames through a session
//
// LAYOUT (written by the C test from C's sizeof / offsetof / field types / enum constants):
//   version <dynem_version()> <dynem_version_string()>
//   struct <c name> <sizeof>
//   field <c name> <field> <offsetof> <sizeof> <class> <count>
//   enum <C# enum> <C# member> <value>
// class: b uint8/char, i int32, u uint32, l int64, q uint64, f float, d double, p pointer,
// e enum, s struct; count: array elements (1 for a scalar). Every line is checked against
// Marshal.SizeOf / Marshal.OffsetOf and the field's type (a fixed buffer's element type and
// length) of the C# type named after the C one (dynem_colour_frame → Dynem.ColourFrame), and
// the enum lines against the C# enums' values; every struct, field, enum and enum member of
// Dynem.cs must appear in it. FRAMES: the C test's records (see Read* below). OUTPUT: the
// values of the published lighting, the session counters, two engine.h calls and
// dynem_sh_to_unity_l2 of the snapshot, in the order and encoding of the C test's serialise(), which compares the two byte for byte.
// Exit 0 when every check passed; otherwise "FAIL: ..." lines on stderr and exit 1.
using System;
using System.Collections.Generic;
using System.IO;
using System.Reflection;
using System.Runtime.CompilerServices;
using System.Runtime.InteropServices;
using System.Text;
using Dynem;

static unsafe class BindingTest
{
    static int failures;

    static void Fail(string what)
    {
        Console.Error.WriteLine("FAIL: " + what);
        ++failures;
    }

    static void Expect(bool ok, string what)
    {
        if (!ok) Fail(what);
    }

    // ---- layout -------------------------------------------------------------------------

    static string CSharpName(string cName)
    {
        var sb = new StringBuilder();
        foreach (string part in cName.Substring("dynem_".Length).Split('_'))
            sb.Append(char.ToUpperInvariant(part[0])).Append(part.Substring(1));
        return sb.ToString();
    }

    // Bytes of a field as C sees it: a fixed buffer's length × element size, else its type's.
    static int FieldSize(FieldInfo f)
    {
        var fixedBuffer = (FixedBufferAttribute)Attribute.GetCustomAttribute(f, typeof(FixedBufferAttribute));
        if (fixedBuffer != null) return fixedBuffer.Length * Marshal.SizeOf(fixedBuffer.ElementType);
        Type t = f.FieldType.IsEnum ? Enum.GetUnderlyingType(f.FieldType) : f.FieldType;
        return Marshal.SizeOf(t);
    }

    // The table's class of a C# field type (see LAYOUT above); '?' for one C has no class for.
    static char TypeClass(Type t)
    {
        if (t.IsEnum) return Enum.GetUnderlyingType(t) == typeof(int) ? 'e' : '?';
        if (t == typeof(byte)) return 'b';
        if (t == typeof(int)) return 'i';
        if (t == typeof(uint)) return 'u';
        if (t == typeof(long)) return 'l';
        if (t == typeof(ulong)) return 'q';
        if (t == typeof(float)) return 'f';
        if (t == typeof(double)) return 'd';
        if (t == typeof(IntPtr)) return 'p';
        return t.IsValueType && !t.IsPrimitive ? 's' : '?';
    }

    // A field's class and element count as C sees it: a fixed buffer's element type and length.
    static void FieldClass(FieldInfo f, out char cls, out int count)
    {
        var fixedBuffer = (FixedBufferAttribute)Attribute.GetCustomAttribute(f, typeof(FixedBufferAttribute));
        cls = TypeClass(fixedBuffer != null ? fixedBuffer.ElementType : f.FieldType);
        count = fixedBuffer != null ? fixedBuffer.Length : 1;
    }

    static void CheckField(string[] w, Type t, FieldInfo f)
    {
        string name = w[1] + "." + w[2];
        long offset = (long)Marshal.OffsetOf(t, w[2]);
        Expect(offset == long.Parse(w[3]), name + ": Marshal.OffsetOf " + offset + ", C offsetof " + w[3]);
        int fieldSize = FieldSize(f);
        Expect(fieldSize == int.Parse(w[4]), name + ": size " + fieldSize + ", C " + w[4]);
        char cls;
        int count;
        FieldClass(f, out cls, out count);
        Expect(w.Length == 7 && cls == w[5][0] && count == int.Parse(w[6]),
               name + ": C# type " + cls + "x" + count + " (" + f.FieldType.Name + "), C " +
                   (w.Length == 7 ? w[5] + "x" + w[6] : "no class"));
    }

    static void CheckEnumValue(string[] w, Assembly binding, Dictionary<Type, HashSet<string>> seen)
    {
        Type t = binding.GetType("Dynem." + w[1]);
        if (t == null || !t.IsEnum) {
            Fail("enum " + w[1] + ": no such enum in Dynem.cs");
            return;
        }
        if (!seen.ContainsKey(t)) seen[t] = new HashSet<string>();
        if (!Enum.IsDefined(t, w[2])) {
            Fail("Dynem." + w[1] + "." + w[2] + ": no such member");
            return;
        }
        seen[t].Add(w[2]);
        int value = (int)Convert.ChangeType(Enum.Parse(t, w[2]), typeof(int));
        Expect(value == int.Parse(w[3]), "Dynem." + w[1] + "." + w[2] + " = " + value + ", C " + w[3]);
    }

    static void CheckLayout(string path)
    {
        var seen = new Dictionary<Type, HashSet<string>>();
        Assembly binding = typeof(Dynem.Camera).Assembly;
        foreach (string line in File.ReadAllLines(path)) {
            string[] w = line.Split(' ');
            if (w[0] == "version") {
                Expect(Native.dynem_version().ToString() == w[1], "dynem_version() " + Native.dynem_version() + ", C " + w[1]);
                Expect(Native.VersionString() == w[2], "dynem_version_string() \"" + Native.VersionString() + "\", C " + w[2]);
                continue;
            }
            if (w[0] == "enum") {
                CheckEnumValue(w, binding, seen);
                continue;
            }
            Type t = binding.GetType("Dynem." + CSharpName(w[1]));
            if (t == null) {
                Fail(w[1] + ": no Dynem." + CSharpName(w[1]) + " in Dynem.cs");
                continue;
            }
            if (!seen.ContainsKey(t)) seen[t] = new HashSet<string>();
            if (w[0] == "struct") {
                int size = Marshal.SizeOf(t);
                Expect(size == int.Parse(w[2]), w[1] + ": Marshal.SizeOf " + size + ", C sizeof " + w[2]);
                continue;
            }
            FieldInfo f = t.GetField(w[2], BindingFlags.Public | BindingFlags.Instance);
            if (f == null) {
                Fail(w[1] + "." + w[2] + ": no such field in Dynem." + t.Name);
                continue;
            }
            seen[t].Add(w[2]);
            CheckField(w, t, f);
        }
        // everything Dynem.cs mirrors is in the table (a struct, field, enum or enum member
        // C does not have fails)
        foreach (Type t in binding.GetTypes()) {
            if (t.Namespace != "Dynem" || !t.IsValueType || t.IsNested) continue;
            if (!seen.ContainsKey(t)) {
                Fail("Dynem." + t.Name + " is not in C's layout table");
                continue;
            }
            if (t.IsEnum) {
                foreach (string member in Enum.GetNames(t))
                    Expect(seen[t].Contains(member), "Dynem." + t.Name + "." + member + " is not in C's enum table");
                continue;
            }
            foreach (FieldInfo f in t.GetFields(BindingFlags.Public | BindingFlags.NonPublic | BindingFlags.Instance))
                Expect(seen[t].Contains(f.Name), "Dynem." + t.Name + "." + f.Name + " is not in C's layout table");
        }
    }

    // ---- frames -------------------------------------------------------------------------

    static Dynem.Camera ReadCamera(BinaryReader r)
    {
        var c = new Dynem.Camera();
        c.width = r.ReadInt32();
        c.height = r.ReadInt32();
        c.intrinsics.fx = r.ReadSingle();
        c.intrinsics.fy = r.ReadSingle();
        c.intrinsics.cx = r.ReadSingle();
        c.intrinsics.cy = r.ReadSingle();
        c.intrinsics.distortion_count = r.ReadInt32();
        for (int i = 0; i < 5; ++i) c.intrinsics.distortion[i] = r.ReadSingle();
        for (int i = 0; i < 16; ++i) c.pose[i] = r.ReadSingle();
        return c;
    }

    // 'C' NV21 or 'Y' YUV_420_888: camera, timestamp, format, chroma pixel stride, 3 strides,
    // Y bytes, chroma bytes, offsets of the 2nd and 3rd plane in the chroma bytes.
    static void PushColour(Session s, BinaryReader r)
    {
        var f = new ColourFrame { struct_size = (uint)Marshal.SizeOf(typeof(ColourFrame)) };
        f.camera = ReadCamera(r);
        f.timestamp = r.ReadDouble();
        f.format = (PixelFormat)r.ReadInt32();
        f.chroma_pixel_stride = r.ReadInt32();
        for (int i = 0; i < 3; ++i) f.strides[i] = r.ReadInt32();
        byte[] luma = r.ReadBytes(r.ReadInt32());
        byte[] chroma = r.ReadBytes(r.ReadInt32());
        int second = r.ReadInt32(), third = r.ReadInt32();
        fixed (byte* y = luma) fixed (byte* c = chroma) {
            f.planes_0 = (IntPtr)y;
            f.planes_1 = (IntPtr)(c + second);
            f.planes_2 = third < 0 ? IntPtr.Zero : (IntPtr)(c + third);
            s.PushColour(ref f); // synchronous session: done with the planes when it returns
        }
    }

    // 'D': camera, timestamp, point count, the points.
    static void PushDepth(Session s, BinaryReader r)
    {
        var f = new DepthFrame { struct_size = (uint)Marshal.SizeOf(typeof(DepthFrame)) };
        f.camera = ReadCamera(r);
        f.timestamp = r.ReadDouble();
        f.point_count = r.ReadUInt32();
        var points = new float[4 * f.point_count];
        for (int i = 0; i < points.Length; ++i) points[i] = r.ReadSingle();
        fixed (float* p = points) {
            f.points = (IntPtr)p;
            s.PushDepth(ref f);
        }
    }

    // 'I': camera, timestamp, format, units_per_metre, depth stride, depth bytes,
    // confidence format, confidence stride, confidence bytes.
    static void PushDepthImage(Session s, BinaryReader r)
    {
        var d = new DepthImage { struct_size = (uint)Marshal.SizeOf(typeof(DepthImage)) };
        d.camera = ReadCamera(r);
        d.timestamp = r.ReadDouble();
        d.format = (DepthFormat)r.ReadInt32();
        d.units_per_metre = r.ReadSingle();
        d.depth_stride = r.ReadInt32();
        byte[] depth = r.ReadBytes(r.ReadInt32());
        d.confidence_format = (ConfidenceFormat)r.ReadInt32();
        d.confidence_stride = r.ReadInt32();
        byte[] confidence = r.ReadBytes(r.ReadInt32());
        fixed (byte* z = depth) fixed (byte* c = confidence) {
            d.depth = (IntPtr)z;
            d.confidence = (IntPtr)c;
            s.PushDepthImage(ref d);
        }
    }

    // ---- output: the C test's serialise() --------------------------------------------------

    static void WriteFloats(BinaryWriter w, float* v, int n)
    {
        for (int i = 0; i < n; ++i) w.Write(v[i]);
    }

    static void WriteString(BinaryWriter w, string s)
    {
        byte[] b = Encoding.UTF8.GetBytes(s ?? "(null)");
        w.Write(b.Length);
        w.Write(b);
    }

    static void WriteCorrection(BinaryWriter w, ref ColourCorrection c)
    {
        fixed (float* m = c.matrix) WriteFloats(w, m, 12);
        fixed (float* m = c.inverse) WriteFloats(w, m, 12);
    }

    static void WriteEngine(BinaryWriter w, ref EngineLighting e)
    {
        fixed (float* p = e.unity_sh) WriteFloats(w, p, 27);
        fixed (float* p = e.unity_shader) WriteFloats(w, p, 28);
        w.Write(e.has_main_light);
        fixed (float* p = e.main_light_direction) WriteFloats(w, p, 3);
        fixed (float* p = e.unity_light_forward) WriteFloats(w, p, 3);
        fixed (float* p = e.main_light_colour) WriteFloats(w, p, 3);
        fixed (float* p = e.arcore_colour_correction) WriteFloats(w, p, 4);
        fixed (float* p = e.arcore_sh) WriteFloats(w, p, 27);
        fixed (float* p = e.webxr_sh) WriteFloats(w, p, 27);
    }

    static void WriteLighting(BinaryWriter w, ref SessionLighting l)
    {
        w.Write(l.version);
        w.Write(l.frame_index);
        w.Write(l.timestamp);
        w.Write(l.bands);
        w.Write(l.shade_bands);
        fixed (float* sh = l.sh) WriteFloats(w, sh, l.bands * l.bands * 3);
        WriteCorrection(w, ref l.correction);
        w.Write(l.covered_solid_angle);
        WriteEngine(w, ref l.engine);
        FrameStats st = l.stats; // stage times differ between runs: not written
        w.Write(st.index);
        w.Write(st.timestamp);
        w.Write(st.colour_timestamp);
        w.Write(st.points);
        w.Write(st.placed);
        w.Write(st.reliable);
        w.Write(st.filled);
        w.Write(st.pairs);
        w.Write(st.mse);
        w.Write(st.accepted);
        w.Write((int)st.outcome);
        w.Write(st.em_pixels_changed);
        WriteCorrection(w, ref st.correction);
        WriteString(w, Native.Utf8(Native.dynem_frame_outcome_string(st.outcome)));
    }

    static void WriteStats(BinaryWriter w, SessionStats s)
    {
        w.Write(s.colour_pushed);
        w.Write(s.depth_pushed);
        w.Write(s.depth_processed);
        w.Write(s.depth_accepted);
        w.Write(s.failed);
        w.Write((int)s.last_failure);
    }

    // ---- the session run ------------------------------------------------------------------

    static SessionDesc ReadSessionDesc(BinaryReader r)
    {
        var d = new SessionDesc { struct_size = (uint)Marshal.SizeOf(typeof(SessionDesc)) };
        d.acquirer.struct_size = (uint)Marshal.SizeOf(typeof(AcquirerDesc));
        d.acquirer.depth_width = r.ReadInt32();
        d.acquirer.depth_height = r.ReadInt32();
        d.acquirer.em_width = r.ReadInt32();
        d.acquirer.em_height = r.ReadInt32();
        for (int i = 0; i < 3; ++i) d.acquirer.origin[i] = r.ReadSingle();
        d.bands = r.ReadInt32();
        d.synchronous = 1;
        return d;
    }

    static void ExpectThrows(Action call, Status status, string text, string what)
    {
        try {
            call();
            Fail(what + ": no exception");
        } catch (DynemException e) {
            Expect(e.Status == status, what + ": status " + e.Status + ", expected " + status);
            Expect(e.Message.Contains(text), what + ": message \"" + e.Message + "\" lacks \"" + text + "\"");
        }
    }

    static readonly List<string> logged = new List<string>();
    static readonly LogCallback logCallback = (level, message, user) => {
        if (level == LogLevel.Error) logged.Add(Native.Utf8(message));
    };

    // A context whose logger is a C# delegate: a failure's message reaches it as well as
    // dynem_last_error().
    static void CheckLogger()
    {
        using (Context logging = Context.Create(Marshal.GetFunctionPointerForDelegate(logCallback))) {
            var bad = new SessionDesc { bands = 99, synchronous = 1 };
            string thrown = null;
            try {
                Session.Create(logging, ref bad).Dispose();
            } catch (DynemException e) {
                thrown = e.Message;
            }
            Expect(thrown != null && logged.Count == 1 && thrown.EndsWith(logged[0]) && logged[0].Contains("desc.bands 99"),
                   "logger got [" + string.Join("|", logged) + "], exception \"" + thrown + "\"");
        }
    }

    static void CheckRefusals(Context ctx, Session s)
    {
        var bad = new SessionDesc { bands = 99, synchronous = 1 };
        ExpectThrows(() => Session.Create(ctx, ref bad).Dispose(), Status.InvalidArgument, "desc.bands 99",
                     "session with 99 bands");
        CheckLogger();
        var noPlanes = new ColourFrame { format = PixelFormat.NV21 };
        noPlanes.camera.width = 160;
        noPlanes.camera.height = 120;
        ExpectThrows(() => s.PushColour(ref noPlanes), Status.InvalidArgument, "dynem_session_push_colour",
                     "colour frame without planes");
        var l = new SessionLighting();
        Expect(!s.TryGetLighting(ref l), "lighting before any frame");
        var none = new UnityDraw();
        ExpectThrows(() => UnityPlugin.SetDraw(ref none), Status.InvalidArgument, "projection is all zero",
                     "unity draw without projection");
        ExpectThrows(() => UnityPlugin.SetAssetPath(""), Status.InvalidArgument, "empty", "empty asset path");
        Expect(UnityPlugin.EventId(UnityEvent.Draw) == -1, "event id without UnityPluginLoad");
        Expect(UnityPlugin.RenderEventFunc() != IntPtr.Zero && UnityPlugin.RenderEventAndDataFunc() != IntPtr.Zero,
               "render-event functions");
    }

    static void CheckUnitySetters(Session s)
    {
        var d = new UnityDraw();
        for (int i = 0; i < 16; ++i) {
            d.view[i] = i % 5 == 0 ? 1 : 0;
            d.projection[i] = i % 5 == 0 ? 1 : 0;
            d.model[i] = i % 5 == 0 ? (i == 0 ? -1 : 1) : 0; // glTFast's Scale(-1, 1, 1)
        }
        UnityPlugin.SetDraw(ref d);
        d.model[0] = 1; // no importer flip: refused, with the reason
        UnityDraw proper = d;
        ExpectThrows(() => UnityPlugin.SetDraw(ref proper), Status.InvalidArgument, "model does not mirror",
                     "unity draw with a proper model");
        UnityPlugin.SetSession(s);
        UnityPlugin.SetAssetPath("/nonexistent/baked.glb");
        UnityPlugin.SetSession(null);
    }

    // UnityPlugin.SetSession holds a reference on the session's handle: a Session disposed
    // while the plugin has it stays open (not destroyed) until SetSession(another) or
    // SetSession(null) lets it go; a closed one is refused. (dynem_unity_set_session needs
    // no UnityPluginLoad: it only stores the pointer.)
    static void CheckPluginKeepsItsSession(Context ctx, SessionDesc desc)
    {
        Session a = Session.Create(ctx, ref desc), b = Session.Create(ctx, ref desc);
        UnityPlugin.SetSession(a);
        a.Dispose();
        Expect(!a.IsClosed, "a Session disposed while the plugin has it was destroyed");
        UnityPlugin.SetSession(b);
        Expect(a.IsClosed, "the plugin's previous session was not released by SetSession(another)");
        UnityPlugin.SetSession(b); // the same one again: one reference still
        b.Dispose();
        Expect(!b.IsClosed, "a Session disposed while the plugin has it was destroyed (2nd)");
        UnityPlugin.SetSession(null);
        Expect(b.IsClosed, "the plugin's session was not released by SetSession(null)");
        bool refused = false;
        try {
            UnityPlugin.SetSession(a);
        } catch (ObjectDisposedException) {
            refused = true;
        }
        Expect(refused, "UnityPlugin.SetSession accepted a closed session");
        UnityPlugin.SetSession(null);
    }

    // After the comparison: set_origin keeps the published lighting, reset withdraws it.
    static void CheckOriginAndReset(Session s)
    {
        var l = new SessionLighting();
        ExpectThrows(() => s.SetOrigin(float.NaN, 0, 0), Status.InvalidArgument, "dynem_session_set_origin",
                     "NaN origin");
        s.SetOrigin(0.1f, 1.0f, -0.2f);
        Expect(s.TryGetLighting(ref l), "lighting kept after set_origin");
        s.Reset();
        Expect(!s.TryGetLighting(ref l), "lighting withdrawn by reset");
    }

    static void RunSession(string framesPath, string outputPath)
    {
        using (var r = new BinaryReader(File.OpenRead(framesPath)))
        using (var w = new BinaryWriter(File.Create(outputPath)))
        using (Context ctx = Context.Create()) {
            SessionDesc desc = ReadSessionDesc(r);
            using (Session s = Session.Create(ctx, ref desc)) {
                CheckRefusals(ctx, s);
                CheckUnitySetters(s);
                CheckPluginKeepsItsSession(ctx, desc);
                var unityCamera = new float[16];
                for (int i = 0; i < 16; ++i) unityCamera[i] = r.ReadSingle();
                for (int kind; (kind = r.ReadByte()) != 'E';) {
                    if (kind == 'C' || kind == 'Y') PushColour(s, r);
                    else if (kind == 'D') PushDepth(s, r);
                    else if (kind == 'I') PushDepthImage(s, r);
                    else throw new InvalidDataException("unknown record " + kind);
                }
                s.Flush();
                var l = new SessionLighting();
                Expect(s.TryGetLighting(ref l), "no lighting after the sequence");
                WriteLighting(w, ref l);
                WriteStats(w, s.GetStats());
                // engine.h straight from the snapshot's coefficients
                var e = new EngineLighting();
                ColourCorrection corr = l.correction;
                Native.Check(Native.dynem_engine_lighting_from_sh(l.bands, l.sh, &corr, ref e),
                             "dynem_engine_lighting_from_sh");
                WriteEngine(w, ref e);
                var pose = new float[16];
                Engine.PoseFromUnityCamera(unityCamera, pose);
                fixed (float* p = pose) WriteFloats(w, p, 16);
                var fullL2 = new float[27];
                Engine.UnityL2FromSh(l.bands, l.sh, fullL2);
                fixed (float* p = fullL2) WriteFloats(w, p, 27);
                for (int i = 0; i <= SessionLighting.StageCount; ++i)
                    WriteString(w, Native.Utf8(Native.dynem_session_stage_name(i)));
                WriteString(w, Native.StatusString(Status.InvalidArgument));
                CheckOriginAndReset(s);
            }
        }
    }

    static int Main(string[] args)
    {
        try {
            if (args.Length == 2 && args[0] == "layout") {
                CheckLayout(args[1]);
            } else if (args.Length == 4 && args[0] == "session") {
                CheckLayout(args[1]);
                if (failures == 0) RunSession(args[2], args[3]);
            } else {
                Console.Error.WriteLine("usage: BindingTest.exe layout LAYOUT | session LAYOUT FRAMES OUTPUT");
                return 2;
            }
        } catch (Exception e) {
            Fail(e.ToString());
        }
        if (failures == 0) Console.WriteLine("BindingTest: all checks passed");
        return failures == 0 ? 0 : 1;
    }
}
