// DynemLighting.cs — a small AR Foundation sample over Dynem.cs: camera and environment-depth
// CPU images go into a dynem session; each frame the published lighting drives the scene's
// ambient probe and main light, and the native plugin draws the baked object.
//
// Lighting: engine.unity_sh is the ambient WITHOUT the main light (ARCore's convention,
// include/dynem/engine.h): ambient probe + the directional light (unity_light_forward,
// main_light_colour) = the environment. Without a directional light assigned, the probe gets
// the full SH of the snapshot instead (dynem_sh_to_unity_l2 of lighting.sh).
//
// Light colour: written for a project in the Linear colour space, either setting of
// GraphicsSettings.lightsUseLinearIntensity (URP / HDRP: on; built-in: off by default).
//
// iOS: only the lighting path (session, ambient probe, main light) applies there; the plugin
// draw does not (Unity calls UnityPluginLoad for a static "__Internal" plugin only when a
// custom AppController registers it with UnityRegisterRenderingPluginV5, and the plugin
// draws with GL, not Metal): set drawObject = false and let Unity draw the object.
//
// NOT COMPILED OR RUN in dynem's tree (no UnityEngine there): it is written against AR
// Foundation 5 (ARCameraManager, AROcclusionManager, XRCpuImage) and Unity 2021.3+, OpenGLES3
// (the plugin draws with GL only). Set-up and what is tested: examples/unity/README.md.
using System;
using System.Collections;
using System.Runtime.InteropServices;
using Unity.Collections.LowLevel.Unsafe;
using UnityEngine;
using UnityEngine.Rendering;
using UnityEngine.XR.ARFoundation;
using UnityEngine.XR.ARSubsystems;
using Dynem;

public unsafe class DynemLighting : MonoBehaviour
{
    public ARCameraManager cameraManager;
    public AROcclusionManager occlusionManager;  // Environment Depth enabled
    public Light mainLight;                      // a directional light
    public Transform anchor;                     // where the baked object stands (glTFast axes, see unity.h)
    public string bakedGlb = "baked.glb";        // `dynem bake` output, in StreamingAssets (extract on Android)
    public bool drawObject = true;               // the plugin draws the baked object (Android GLES3 only)

    Context context;
    Session session;
    int depthWidth, depthHeight;                 // the session's RGB-D size = the depth image's
    double lastDepthTimestamp = double.NaN;      // the environment depth image pushed last

    void OnEnable() { cameraManager.frameReceived += OnCameraFrame; }
    void OnDisable() { cameraManager.frameReceived -= OnCameraFrame; }

    IEnumerator Start()
    {
        context = Context.Create();
        if (!drawObject) yield break;
        // CREATE loads the asset from the path set last; issued again after a failure (a file
        // not extracted yet) or a new path, it retries (include/dynem/unity.h)
        UnityPlugin.SetAssetPath(System.IO.Path.Combine(Application.persistentDataPath, bakedGlb));
        GL.IssuePluginEvent(UnityPlugin.RenderEventFunc(), UnityPlugin.EventId(UnityEvent.Create));
        var endOfFrame = new WaitForEndOfFrame();
        while (true) {
            yield return endOfFrame;
            DrawObject();
        }
    }

    void OnDestroy()
    {
        UnityPlugin.SetSession(null);  // returns once no draw uses the session, then lets it go
        if (drawObject) GL.IssuePluginEvent(UnityPlugin.RenderEventFunc(), UnityPlugin.EventId(UnityEvent.Release));
        if (session != null) session.Dispose();
        if (context != null) context.Dispose();
    }

    // ---- frames in ------------------------------------------------------------------------

    // The frame's colour image goes in BEFORE its depth image: the acquirer pairs a depth
    // frame with the colour frames pushed before it (within max_colour_dt).
    void OnCameraFrame(ARCameraFrameEventArgs args)
    {
        XRCameraIntrinsics k;
        if (!cameraManager.TryGetIntrinsics(out k)) return;
        float[] pose = CameraPose();
        XRCpuImage depth = default(XRCpuImage);
        bool haveDepth = occlusionManager != null && occlusionManager.TryAcquireEnvironmentDepthCpuImage(out depth);
        try {
            if (haveDepth && session == null) CreateSession(depth.width, depth.height); // at the first depth image
            if (session == null) return;
            XRCpuImage image;
            if (cameraManager.TryAcquireLatestCpuImage(out image))
                using (image) PushColour(image, k, pose);
            // the depth image is updated at its own rate: the same one again is not a new frame
            if (haveDepth && depth.timestamp != lastDepthTimestamp) {
                PushDepth(depth, k, pose);
                lastDepthTimestamp = depth.timestamp;
            }
        } finally {
            if (haveDepth) depth.Dispose();
        }
    }

    // The AR camera's Unity pose → a dynem pose (dynem_pose_from_unity_camera). The CPU images
    // are in the sensor's landscape orientation; the camera transform follows the screen, so
    // turn it about its forward axis by the screen's rotation (check the sign on your device).
    float[] CameraPose()
    {
        Transform t = cameraManager.transform;
        float roll = Screen.orientation == ScreenOrientation.Portrait ? -90f
                   : Screen.orientation == ScreenOrientation.PortraitUpsideDown ? 90f
                   : Screen.orientation == ScreenOrientation.LandscapeRight ? 180f : 0f;
        Matrix4x4 sensor = t.localToWorldMatrix * Matrix4x4.Rotate(Quaternion.Euler(0, 0, roll));
        var unity = new float[16];
        var pose = new float[16];
        UnityPlugin.ToColumnMajor(sensor, unity);
        Engine.PoseFromUnityCamera(unity, pose);
        return pose;
    }

    static Dynem.Camera MakeCamera(int width, int height, XRCameraIntrinsics k, float[] pose)
    {
        // intrinsics are given for k.resolution; scale them to this image, x and y apart (the
        // depth image need not have the camera image's aspect ratio); pixel centres at integers
        float sx = (float)width / k.resolution.x, sy = (float)height / k.resolution.y;
        var c = new Dynem.Camera { width = width, height = height };
        c.intrinsics.fx = k.focalLength.x * sx;
        c.intrinsics.fy = k.focalLength.y * sy;
        c.intrinsics.cx = (k.principalPoint.x + 0.5f) * sx - 0.5f;
        c.intrinsics.cy = (k.principalPoint.y + 0.5f) * sy - 0.5f;
        for (int i = 0; i < 16; ++i) c.pose[i] = pose[i];
        return c;
    }

    static IntPtr Data(XRCpuImage.Plane p) { return (IntPtr)NativeArrayUnsafeUtility.GetUnsafeReadOnlyPtr(p.data); }

    // Android YUV_420_888 (3 planes, chroma pixel stride 1 or 2) or iOS bi-planar CbCr.
    void PushColour(XRCpuImage image, XRCameraIntrinsics k, float[] pose)
    {
        var f = new ColourFrame { format = PixelFormat.YUV420, timestamp = image.timestamp };
        f.camera = MakeCamera(image.width, image.height, k, pose);
        XRCpuImage.Plane y = image.GetPlane(0), u = image.GetPlane(1);
        f.planes_0 = Data(y);
        f.planes_1 = Data(u);
        f.strides[0] = y.rowStride;
        f.strides[1] = u.rowStride;
        f.chroma_pixel_stride = u.pixelStride;
        if (image.planeCount == 3) {
            XRCpuImage.Plane v = image.GetPlane(2);
            f.planes_2 = Data(v);
            f.strides[2] = v.rowStride;
        } else {                                 // interleaved CbCr: V follows U
            f.planes_2 = f.planes_1 + 1;
            f.strides[2] = u.rowStride;
        }
        session.PushColour(ref f);               // worker mode: copied, the image may go
    }

    void PushDepth(XRCpuImage depth, XRCameraIntrinsics k, float[] pose)
    {
        XRCpuImage confidence;
        if (depth.width != depthWidth || depth.height != depthHeight) return;
        var d = new DepthImage { timestamp = depth.timestamp };
        d.format = depth.format == XRCpuImage.Format.DepthFloat32 ? DepthFormat.Float32 : DepthFormat.UInt16;
        d.units_per_metre = 1000;            // DepthUint16: millimetres
        d.camera = MakeCamera(depth.width, depth.height, k, pose); // depth is aligned with the camera image
        XRCpuImage.Plane z = depth.GetPlane(0);
        d.depth = Data(z);
        d.depth_stride = z.rowStride;
        bool haveConfidence = occlusionManager.TryAcquireEnvironmentDepthConfidenceCpuImage(out confidence);
        try {
            if (haveConfidence && confidence.width == depth.width && confidence.height == depth.height) {
                XRCpuImage.Plane c = confidence.GetPlane(0);
                // ARKit: ARConfidenceLevel 0/1/2; ARCore: 0–255
                d.confidence_format = Application.platform == RuntimePlatform.IPhonePlayer
                                          ? ConfidenceFormat.Levels : ConfidenceFormat.UInt8;
                d.confidence = Data(c);
                d.confidence_stride = c.rowStride;
            }
            session.PushDepthImage(ref d);
        } finally {
            if (haveConfidence) confidence.Dispose();
        }
    }

    void CreateSession(int width, int height)
    {
        var desc = new SessionDesc { bands = 3 };
        desc.acquirer.depth_width = depthWidth = width;
        desc.acquirer.depth_height = depthHeight = height;
        desc.acquirer.em_width = 1024;
        desc.acquirer.em_height = 512;
        desc.acquirer.confidence_threshold = 0.5f; // keeps ARKit's "medium" too
        Vector3 o = anchor.position;                // Unity (x, y, z) = dynem (x, y, −z)
        desc.acquirer.origin[0] = o.x;
        desc.acquirer.origin[1] = o.y;
        desc.acquirer.origin[2] = -o.z;
        session = Session.Create(context, ref desc);
        UnityPlugin.SetSession(session); // holds a reference on it until SetSession(null)
    }

    // ---- lighting and drawing ------------------------------------------------------------

    SessionLighting lighting;

    void Update()
    {
        if (session == null || !session.TryGetLighting(ref lighting)) return;
        EngineLighting e = lighting.engine;
        bool withLight = mainLight != null && e.has_main_light != 0;
        var l2 = new float[27];
        if (withLight) {
            for (int i = 0; i < 27; ++i) l2[i] = e.unity_sh[i]; // the ambient without the main light
            SetMainLight(e);
        } else {
            fixed (float* sh = lighting.sh) Engine.UnityL2FromSh(lighting.bands, sh, l2); // the full SH
        }
        var probe = new SphericalHarmonicsL2();
        for (int c = 0; c < 3; ++c)
            for (int i = 0; i < 9; ++i) probe[c, i] = l2[c * 9 + i];
        RenderSettings.ambientMode = AmbientMode.Skybox;
        RenderSettings.ambientProbe = probe;
        if (mainLight != null) mainLight.enabled = withLight;
    }

    // main_light_colour K is linear: Unity must shade albedo · K · max(n·l, 0). The light's
    // linear colour is color.linear · intensity when lightsUseLinearIntensity is on, and
    // (color · intensity).linear (gamma-space product) when it is off; intensity 1 makes
    // the two the same, exactly, so K ≤ 1 is set as color = K.gamma. A brighter K is set as
    // its hue (K / peak, peak = its largest component) times an intensity: peak when linear,
    // peak^(1/2.2) otherwise (Unity's gamma → linear beyond 1 taken as the 2.2 power: close,
    // not exact).
    void SetMainLight(EngineLighting e)
    {
        var forward = new Vector3(e.unity_light_forward[0], e.unity_light_forward[1], e.unity_light_forward[2]);
        mainLight.transform.rotation = Quaternion.LookRotation(forward);
        var colour = new Color(e.main_light_colour[0], e.main_light_colour[1], e.main_light_colour[2]);
        float peak = colour.maxColorComponent;
        if (peak <= 1f) {
            mainLight.color = colour.gamma;
            mainLight.intensity = 1f;
        } else {
            mainLight.color = (colour / peak).gamma;
            mainLight.intensity = GraphicsSettings.lightsUseLinearIntensity ? peak : Mathf.Pow(peak, 1f / 2.2f);
        }
    }

    void DrawObject()
    {
        if (!drawObject) return;
        UnityEngine.Camera cam = cameraManager.GetComponent<UnityEngine.Camera>();
        UnityDraw d = UnityPlugin.DrawFor(cam, anchor, false); // model = localToWorld · Scale(−1, 1, 1)
        UnityPlugin.SetDraw(ref d);
        GL.IssuePluginEvent(UnityPlugin.RenderEventFunc(), UnityPlugin.EventId(UnityEvent.Draw));
    }
}
