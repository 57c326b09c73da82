// DynemModule.h — dynem in Unreal: the module loads libdynem at startup
// (FPlatformProcess::GetDllHandle) and resolves the functions it uses, owns one context and
// one session (worker mode), forwards the AR frames the game hands it (game thread), and
// draws the baked object lit by the session's latest lighting from the render thread
// (ENQUEUE_RENDER_COMMAND → the RHI thread, where the OpenGL RHI's context is current →
// dynem_session_draw). A skeleton, not compiled in dynem's tree: examples/unreal/README.md.
//
// Frames are dynem's (include/dynem/dynem.h: right-handed, +Y up, metres; poses camera →
// world with OpenCV camera axes). DynemFromUnreal converts an Unreal location,
// DynemPoseFromUnrealCamera an Unreal camera transform, UnrealFromDynemDirection a dynem
// direction (the session's main light) back. The module is DynemAR: a module named Dynem
// would get UnrealBuildTool's DYNEM_API macro, which is libdynem's own export macro.
#pragma once

#include "CoreMinimal.h"
#include "Modules/ModuleManager.h"

#include "dynem/session.h"

struct FDynemApi;

class DYNEMAR_API FDynemModule : public IModuleInterface
{
public:
	static FDynemModule& Get() { return FModuleManager::LoadModuleChecked<FDynemModule>("DynemAR"); }

	virtual void StartupModule() override;
	virtual void ShutdownModule() override;
	bool IsLoaded() const { return Library != nullptr; }

	// Game thread. Desc as dynem_session_create takes it (acquirer depth size = the depth
	// images' size); synchronous is forced to 0 so pushes only copy.
	bool StartSession(const dynem_session_desc& Desc);
	void StopSession();
	bool PushColour(const dynem_colour_frame& Frame);
	bool PushDepth(const dynem_depth_frame& Frame);
	bool PushDepthImage(const dynem_depth_image& Image);
	// Any thread. False before the first accepted frame.
	bool GetLighting(dynem_session_lighting& Out) const;

	// Game thread: the baked .glb (`dynem bake`), loaded on the RHI thread at the next draw.
	void SetAssetPath(const FString& BakedGlb);
	// Game thread: enqueues one draw through the colour camera (dynem's pinhole camera and
	// pose: the image the AR background shows) with the object at Model (baked glTF axes →
	// dynem world, column-major), into Viewport of the framebuffer bound at that point.
	void Draw(const dynem_camera& Camera, const float Model[16], const FIntRect& Viewport);

	// Unreal (X forward, Y right, Z up: left-handed, centimetres) → dynem (x right, y up,
	// −z forward: right-handed, metres): M(P) / WorldToMeters with M(v) = (v.Y, v.Z, −v.X),
	// a reflection (det M = −1), as the change of handedness needs. WorldToMeters: the
	// world settings' WorldToMeters, 100 by default.
	static FVector3f DynemFromUnreal(const FVector& P, double WorldToMeters = 100.0)
	{
		return FVector3f((float)(P.Y / WorldToMeters), (float)(P.Z / WorldToMeters), (float)(-P.X / WorldToMeters));
	}

	// An Unreal camera's world transform — what Unreal's AR plugins (ARCore, ARKit) give:
	// the tracked camera in Unreal's world, e.g. the AR pawn's UCameraComponent
	// GetComponentTransform(), which the AR plugin drives; the camera looks along its +X,
	// +Y right, +Z up — as a dynem pose for dynem_camera.pose (camera → world, column-major,
	// OpenCV camera axes x right, y down, z forward; metres) in the dynem world of
	// DynemFromUnreal. With right / up / forward the transform's unit Y / Z / X axes (its
	// scale ignored), the pose's columns are M(right), M(−up), M(forward) and
	// M(location) / WorldToMeters (M as above): the rotation is M · R · K, K the camera axes'
	// change (x right, y down, z forward) → (X forward, Y right, Z up), det K = −1, so
	// det = +1 (a rotation, as a pose must be). Only the translation is scaled (cm → m).
	// Do not pass the pose of ARCore's / ARKit's own SDK through this: that one is already
	// right-handed, +Y up, metres: use dynem_pose_from_opengl_camera on it (but then the
	// dynem world is the SDK's, not DynemFromUnreal's: use one of the two for every pose).
	static void DynemPoseFromUnrealCamera(const FTransform& Camera, float Out[16], double WorldToMeters = 100.0)
	{
		const FVector Columns[4] = {Camera.GetUnitAxis(EAxis::Y), -Camera.GetUnitAxis(EAxis::Z),
		                            Camera.GetUnitAxis(EAxis::X), Camera.GetLocation() / WorldToMeters};
		for (int C = 0; C < 4; ++C)
		{
			Out[4 * C + 0] = (float)Columns[C].Y;
			Out[4 * C + 1] = (float)Columns[C].Z;
			Out[4 * C + 2] = (float)-Columns[C].X;
			Out[4 * C + 3] = C == 3 ? 1.0f : 0.0f;
		}
	}

	// A dynem-world direction (e.g. lighting.engine.main_light_direction, towards the light)
	// in Unreal's world, for poses made by DynemPoseFromUnrealCamera: M⁻¹(d) = (−d.z, d.x, d.y).
	// A directional light's forward vector is the opposite (the way its light travels).
	static FVector UnrealFromDynemDirection(const float D[3])
	{
		return FVector(-D[2], D[0], D[1]);
	}

private:
	bool Resolve();
	void DrawOnRhiThread(const dynem_render_frame_desc& Frame, const FString& Path);
	void ReleaseGl();
	bool Check(dynem_status Status, const TCHAR* Call) const;

	void* Library = nullptr;
	void* EglLibrary = nullptr;
	TUniquePtr<FDynemApi> Api;
	dynem_context* Context = nullptr;
	dynem_session* Session = nullptr;
	FString AssetPath;
	// RHI thread only
	dynem_renderer* Renderer = nullptr;
	dynem_render_asset* Asset = nullptr;
	FString LoadedPath;
	bool bGlFailed = false;
};
