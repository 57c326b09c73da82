// DynemModule.h — dynem in Unreal: the module loads libdynem at startup
// (FPlatformProcess::GetDllHandle) and resolves the functions it uses, owns one context and
// one session (worker mode), forwards the AR frames the game hands it (game thread), and
// draws the baked object lit by the session's latest lighting from the render thread
// (ENQUEUE_RENDER_COMMAND → the RHI thread, where the OpenGL RHI's context is current →
// dynem_session_draw). A skeleton, not compiled in dynem's tree: examples/unreal/README.md.
//
// Frames are dynem's (include/dynem/dynem.h: right-handed, +Y up, metres; poses camera →
// world with OpenCV camera axes). DynemFromUnreal converts an Unreal location.
#pragma once

#include "CoreMinimal.h"
#include "Modules/ModuleManager.h"

#include "dynem/session.h"

struct FDynemApi;

class DYNEM_API FDynemModule : public IModuleInterface
{
public:
	static FDynemModule& Get() { return FModuleManager::LoadModuleChecked<FDynemModule>("Dynem"); }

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
	// −z forward: right-handed, metres): (Y, Z, −X) / 100, a reflection, as the change of
	// handedness needs.
	static FVector3f DynemFromUnreal(const FVector& P)
	{
		return FVector3f((float)P.Y, (float)P.Z, (float)-P.X) / 100.0f;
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
