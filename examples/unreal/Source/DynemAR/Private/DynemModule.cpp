// DynemModule.cpp — see DynemModule.h. Not compiled in dynem's tree.
#include "DynemModule.h"

#include "DynamicRHI.h"
#include "HAL/PlatformProcess.h"
#include "RHICommandList.h"
#include "RenderingThread.h"

DEFINE_LOG_CATEGORY_STATIC(LogDynem, Log, All);

// Every libdynem function the module calls, resolved by name at startup (nothing is
// linked at load time, DynemAR.Build.cs: a missing library is a log line, not a crash).
#define DYNEM_FUNCTIONS(X)                                                                         \
	X(dynem_last_error) X(dynem_context_create) X(dynem_context_destroy)                           \
	X(dynem_session_create) X(dynem_session_destroy) X(dynem_session_push_colour)                   \
	X(dynem_session_push_depth) X(dynem_session_push_depth_image) X(dynem_session_lighting_get)     \
	X(dynem_session_draw) X(dynem_renderer_create) X(dynem_renderer_destroy)                        \
	X(dynem_render_asset_load) X(dynem_render_asset_destroy)

struct FDynemApi
{
#define DYNEM_POINTER(Name) decltype(&::Name) Name = nullptr;
	DYNEM_FUNCTIONS(DYNEM_POINTER)
#undef DYNEM_POINTER
};

IMPLEMENT_MODULE(FDynemModule, DynemAR)

void FDynemModule::StartupModule()
{
	Library = FPlatformProcess::GetDllHandle(DYNEM_LIBRARY_FILE);
	if (!Library)
	{
		UE_LOG(LogDynem, Error, TEXT("%s not found: dynem is inactive"), DYNEM_LIBRARY_FILE);
		return;
	}
	Api = MakeUnique<FDynemApi>();
	if (!Resolve())
	{
		FPlatformProcess::FreeDllHandle(Library);
		Library = nullptr;
		return;
	}
	dynem_context_desc Desc = {};
	Desc.struct_size = sizeof Desc;
	if (!Check(Api->dynem_context_create(&Desc, &Context), TEXT("dynem_context_create")))
		Context = nullptr;
}

bool FDynemModule::Resolve()
{
	bool bAll = true;
#define DYNEM_RESOLVE(Name)                                                                        \
	Api->Name = reinterpret_cast<decltype(Api->Name)>(FPlatformProcess::GetDllExport(Library, TEXT(#Name))); \
	if (!Api->Name)                                                                                \
	{                                                                                              \
		UE_LOG(LogDynem, Error, TEXT("%s lacks %s: dynem is inactive"), DYNEM_LIBRARY_FILE, TEXT(#Name)); \
		bAll = false;                                                                              \
	}
	DYNEM_FUNCTIONS(DYNEM_RESOLVE)
#undef DYNEM_RESOLVE
	return bAll;
}

void FDynemModule::ShutdownModule()
{
	StopSession(); // flushes the render commands, releases the GL objects
	if (Api && Context) Api->dynem_context_destroy(Context);
	Context = nullptr;
	if (Library) FPlatformProcess::FreeDllHandle(Library);
	if (EglLibrary) FPlatformProcess::FreeDllHandle(EglLibrary);
	Library = EglLibrary = nullptr;
}

bool FDynemModule::Check(dynem_status Status, const TCHAR* Call) const
{
	if (Status == DYNEM_OK) return true;
	UE_LOG(LogDynem, Warning, TEXT("%s: %s"), Call, UTF8_TO_TCHAR(Api->dynem_last_error()));
	return false;
}

// ---- frames (game thread) ----------------------------------------------------------------

bool FDynemModule::StartSession(const dynem_session_desc& Desc)
{
	if (!Context || Session) return false;
	dynem_session_desc Worker = Desc;
	Worker.struct_size = sizeof Worker;
	Worker.synchronous = 0;
	return Check(Api->dynem_session_create(Context, &Worker, &Session), TEXT("dynem_session_create"));
}

void FDynemModule::StopSession()
{
	if (!Api) return;
	ENQUEUE_RENDER_COMMAND(DynemRelease)([this](FRHICommandListImmediate& RHICmdList)
	{
		RHICmdList.EnqueueLambda([this](FRHICommandListImmediate&) { ReleaseGl(); });
	});
	FlushRenderingCommands(); // no draw uses the session after this
	if (Session) Api->dynem_session_destroy(Session);
	Session = nullptr;
}

bool FDynemModule::PushColour(const dynem_colour_frame& Frame)
{
	return Session && Check(Api->dynem_session_push_colour(Session, &Frame), TEXT("dynem_session_push_colour"));
}

bool FDynemModule::PushDepth(const dynem_depth_frame& Frame)
{
	return Session && Check(Api->dynem_session_push_depth(Session, &Frame), TEXT("dynem_session_push_depth"));
}

bool FDynemModule::PushDepthImage(const dynem_depth_image& Image)
{
	return Session &&
	       Check(Api->dynem_session_push_depth_image(Session, &Image), TEXT("dynem_session_push_depth_image"));
}

bool FDynemModule::GetLighting(dynem_session_lighting& Out) const
{
	Out.struct_size = sizeof Out;
	return Session && Api->dynem_session_lighting_get(Session, &Out) == DYNEM_OK;
}

// ---- drawing ---------------------------------------------------------------------------------

void FDynemModule::SetAssetPath(const FString& BakedGlb) { AssetPath = BakedGlb; }

void FDynemModule::Draw(const dynem_camera& Camera, const float Model[16], const FIntRect& Viewport)
{
	if (!Session || AssetPath.IsEmpty()) return;
	dynem_render_frame_desc Frame = {};
	Frame.struct_size = sizeof Frame;
	Frame.camera = Camera; // pinhole: dynem_render_projection, no engine matrices to convert
	FMemory::Memcpy(Frame.model, Model, sizeof Frame.model);
	Frame.viewport[0] = Viewport.Min.X, Frame.viewport[1] = Viewport.Min.Y;
	Frame.viewport[2] = Viewport.Width(), Frame.viewport[3] = Viewport.Height();
	FString Path = AssetPath;
	ENQUEUE_RENDER_COMMAND(DynemDraw)([this, Frame, Path](FRHICommandListImmediate& RHICmdList)
	{
		// the OpenGL RHI's context is current on the RHI thread, not the render thread
		RHICmdList.EnqueueLambda([this, Frame, Path](FRHICommandListImmediate&) { DrawOnRhiThread(Frame, Path); });
	});
}

static void* (*EglGetProcAddress)(const char*) = nullptr;

static dynem_gl_proc LoadGl(const char* Name, void* UserData)
{
	return EglGetProcAddress ? reinterpret_cast<dynem_gl_proc>(EglGetProcAddress(Name)) : nullptr;
}

void FDynemModule::DrawOnRhiThread(const dynem_render_frame_desc& Frame, const FString& Path)
{
	if (bGlFailed) return;
	if (!Renderer)
	{
		if (FCString::Strcmp(GDynamicRHI->GetName(), TEXT("OpenGL")) != 0)
		{
			UE_LOG(LogDynem, Error, TEXT("RHI %s is not supported (OpenGL ES 3 is): nothing drawn"), GDynamicRHI->GetName());
			bGlFailed = true;
			return;
		}
		EglLibrary = FPlatformProcess::GetDllHandle(TEXT("libEGL.so"));
		EglGetProcAddress = EglLibrary ? reinterpret_cast<void* (*)(const char*)>(
		                                     FPlatformProcess::GetDllExport(EglLibrary, TEXT("eglGetProcAddress")))
		                               : nullptr;
		dynem_renderer_desc Desc = {};
		Desc.struct_size = sizeof Desc;
		Desc.get_proc_address = LoadGl;
		if (!EglGetProcAddress || !Check(Api->dynem_renderer_create(Context, &Desc, &Renderer), TEXT("dynem_renderer_create")))
		{
			Renderer = nullptr;
			bGlFailed = true;
			return;
		}
	}
	if (!Asset || LoadedPath != Path)
	{
		if (Asset) Api->dynem_render_asset_destroy(Asset);
		Asset = nullptr;
		FTCHARToUTF8 Utf8(*Path);
		dynem_render_asset_desc Desc = {};
		Desc.struct_size = sizeof Desc;
		Desc.path = Utf8.Get();
		LoadedPath = Path;
		if (!Check(Api->dynem_render_asset_load(Renderer, &Desc, &Asset), TEXT("dynem_render_asset_load")))
		{
			Asset = nullptr;
			return;
		}
	}
	dynem_status Status = Api->dynem_session_draw(Session, Renderer, Asset, &Frame);
	if (Status != DYNEM_ERROR_NO_DATA) Check(Status, TEXT("dynem_session_draw")); // NO_DATA: no lighting yet
}

void FDynemModule::ReleaseGl()
{
	if (Asset) Api->dynem_render_asset_destroy(Asset);
	if (Renderer) Api->dynem_renderer_destroy(Renderer);
	Asset = nullptr;
	Renderer = nullptr;
	LoadedPath.Empty();
}
