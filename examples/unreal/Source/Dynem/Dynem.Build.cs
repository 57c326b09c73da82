// Dynem.Build.cs — the module links libdynem from ThirdParty/dynem (headers in include/,
// binaries in lib/<platform>/, see examples/unreal/README.md) and stages the shared library
// next to the game's binaries, where FDynemModule::StartupModule loads it with
// FPlatformProcess::GetDllHandle. Not compiled in dynem's tree.
using System.IO;
using UnrealBuildTool;

public class Dynem : ModuleRules
{
	public Dynem(ReadOnlyTargetRules Target) : base(Target)
	{
		PCHUsage = PCHUsageMode.UseExplicitOrSharedPCHs;
		PublicDependencyModuleNames.AddRange(new string[] { "Core", "CoreUObject", "Engine", "Projects", "RenderCore", "RHI" });

		string ThirdParty = Path.Combine(PluginDirectory, "ThirdParty", "dynem");
		PublicIncludePaths.Add(Path.Combine(ThirdParty, "include"));

		if (Target.Platform == UnrealTargetPlatform.Win64)
		{
			string Lib = Path.Combine(ThirdParty, "lib", "Win64");
			PublicAdditionalLibraries.Add(Path.Combine(Lib, "dynem.lib"));
			PublicDelayLoadDLLs.Add("dynem.dll"); // loaded by StartupModule, not at process start
			RuntimeDependencies.Add("$(BinaryOutputDir)/dynem.dll", Path.Combine(Lib, "dynem.dll"));
			PublicDefinitions.Add("DYNEM_LIBRARY_FILE=TEXT(\"dynem.dll\")");
		}
		else if (Target.Platform == UnrealTargetPlatform.Linux || Target.Platform == UnrealTargetPlatform.Android)
		{
			// Android: the arm64-v8a build (an APL file must also add it to the APK's libs/)
			string Arch = Target.Platform == UnrealTargetPlatform.Android ? "Android/arm64-v8a" : "Linux";
			string Lib = Path.Combine(ThirdParty, "lib", Arch);
			PublicAdditionalLibraries.Add(Path.Combine(Lib, "libdynem.so"));
			RuntimeDependencies.Add("$(BinaryOutputDir)/libdynem.so", Path.Combine(Lib, "libdynem.so"));
			PublicDefinitions.Add("DYNEM_LIBRARY_FILE=TEXT(\"libdynem.so\")");
		}
	}
}
