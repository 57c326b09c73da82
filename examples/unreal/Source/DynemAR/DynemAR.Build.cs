// DynemAR.Build.cs — the module takes libdynem's headers from ThirdParty/dynem/include and
// stages the shared library from ThirdParty/dynem/lib/<platform>/ next to the game's
// binaries, where FDynemModule::StartupModule loads it with FPlatformProcess::GetDllHandle
// and resolves every function it calls with GetDllExport (see examples/unreal/README.md).
// Not compiled in dynem's tree.
//
// The module is named DynemAR, not Dynem: UnrealBuildTool defines <MODULE>_API for every
// module, and DYNEM_API is libdynem's own export macro (include/dynem/dynem.h).
//
// Linking: the module calls no libdynem function directly (only through the resolved
// pointers), so nothing needs to be linked, and a missing library must stay a log line:
// - Win64: the import library is linked (PublicAdditionalLibraries) with dynem.dll
//   delay-loaded (PublicDelayLoadDLLs): the DLL is not needed at process start, and since
//   no imported function is ever called, only StartupModule's GetDllHandle loads it.
// - Linux / Android: no PublicAdditionalLibraries. Linking libdynem.so there would record it
//   as a load-time dependency (DT_NEEDED) of the module's library, so a missing libdynem.so
//   would fail the loading of the module (on Android, of the game's whole .so) instead of
//   being the log line StartupModule writes; ELF has no delay-load.
using System.IO;
using UnrealBuildTool;

public class DynemAR : ModuleRules
{
	public DynemAR(ReadOnlyTargetRules Target) : base(Target)
	{
		PCHUsage = PCHUsageMode.UseExplicitOrSharedPCHs;
		PublicDependencyModuleNames.AddRange(new string[] { "Core", "CoreUObject", "Engine", "Projects", "RenderCore", "RHI" });

		string ThirdParty = Path.Combine(PluginDirectory, "ThirdParty", "dynem");
		PublicIncludePaths.Add(Path.Combine(ThirdParty, "include"));

		if (Target.Platform == UnrealTargetPlatform.Win64)
		{
			string Lib = Path.Combine(ThirdParty, "lib", "Win64");
			PublicAdditionalLibraries.Add(Path.Combine(Lib, "dynem.lib"));
			PublicDelayLoadDLLs.Add("dynem.dll"); // never loaded by the loader: see above
			RuntimeDependencies.Add("$(BinaryOutputDir)/dynem.dll", Path.Combine(Lib, "dynem.dll"));
			PublicDefinitions.Add("DYNEM_LIBRARY_FILE=TEXT(\"dynem.dll\")");
		}
		else if (Target.Platform == UnrealTargetPlatform.Linux || Target.Platform == UnrealTargetPlatform.Android)
		{
			// Android: the arm64-v8a build (an APL file must also add it to the APK's libs/).
			// Staged only, not linked: see above.
			string Arch = Target.Platform == UnrealTargetPlatform.Android ? "Android/arm64-v8a" : "Linux";
			string Lib = Path.Combine(ThirdParty, "lib", Arch);
			RuntimeDependencies.Add("$(BinaryOutputDir)/libdynem.so", Path.Combine(Lib, "libdynem.so"));
			PublicDefinitions.Add("DYNEM_LIBRARY_FILE=TEXT(\"libdynem.so\")");
		}
	}
}
