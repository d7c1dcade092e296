//! The dataset: training, validation and test views, each stored as
//! [`PowerOfTwoRenders`], built resumably and shardably from disjoint seed
//! ranges of the procedural generator plus the showcase scenes.
//!
//! Layout on disk: `ROOT/<profile>-<key>/<split>/<view>/` (one store per
//! view). The key hashes the profile's settings and the renderer version,
//! and every view's manifest also records a hash of its scene's content, so
//! a changed generator, scene or renderer never mixes with old renders: a
//! view whose manifest does not match is simply rendered again.
//!
//! Resumable: a finished view has a complete manifest (written last, after
//! every image, each atomically), so a rerun skips it and a killed run loses
//! at most the view in progress. Shardable: `Shard { index, count }` takes
//! every `count`-th view, so machines or jobs can split one dataset.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use dasr_render::procedural::{
    generate_family_scene, generate_scene, GeneratorFlags, Lighting, SceneFamily, TEST_SEEDS, TRAIN_SEEDS,
};
use dasr_render::render::Renderer;
use dasr_render::render::{PreparedScene, RenderSettings};
use dasr_render::{showcase, Scene};
use serde::{Deserialize, Serialize};

use crate::error::{Result, SimulatorError};
use crate::render_store::{render_view, ViewSpec};
use crate::scene_views::{CameraJitter, SceneViews};
use crate::store::{PowerOfTwoRenders, StoreLayout};

/// Which part of the dataset a view belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    /// Training views.
    Train,
    /// Held-out views for validation losses during training.
    Validation,
    /// Test views (Table 1), including the showcase scenes.
    Test,
}

impl Split {
    /// Directory name of the split.
    pub fn name(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Validation => "validation",
            Split::Test => "test",
        }
    }
}

/// Where a view's scene comes from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum ViewSource {
    /// `dasr_render::procedural::generate_scene(seed, default flags)`.
    Procedural {
        /// Generator seed.
        seed: u64,
    },
    /// A named showcase scene.
    Showcase {
        /// Its name.
        name: String,
    },
    /// `dasr_render::procedural::generate_family_scene(family, seed, default flags)`, for a
    /// family other than the rooms (which are [`ViewSource::Procedural`]).
    Generated {
        /// The generator.
        family: SceneFamily,
        /// Generator seed.
        seed: u64,
    },
    /// View `view` of a scene file named by a dataset profile's `[[scenes]]`
    /// (`crate::scene_views`): the file's scene, its camera jittered for views after the
    /// first by the seed `crate::scene_views::view_seed(seed, view)`.
    SceneFile {
        /// The scene file, resolved against the profile's directory.
        path: PathBuf,
        /// The entry's seed.
        seed: u64,
        /// The view's index within the entry.
        view: u32,
        /// The entry's bounds on the camera's move.
        jitter: CameraJitter,
    },
}

impl ViewSource {
    /// Builds the scene.
    pub fn scene(&self) -> Result<Scene> {
        match self {
            ViewSource::Procedural { seed } => Ok(generate_scene(*seed, &GeneratorFlags::default())),
            ViewSource::Showcase { name } => Ok(showcase::showcase(name)?),
            ViewSource::Generated { family, seed } => {
                Ok(generate_family_scene(*family, *seed, &GeneratorFlags::default()).0)
            }
            ViewSource::SceneFile { path, seed, view, jitter } => {
                let scene = dasr_render::scene_file::load_scene_file(path)?;
                Ok(crate::scene_views::jittered_scene(scene, *seed, *view, *jitter))
            }
        }
    }
}

/// One view to render.
#[derive(Clone, Debug, PartialEq)]
pub struct ViewPlan {
    /// The split.
    pub split: Split,
    /// Unique name within the split, e.g. `proc-000012` or `showcase-library`.
    pub name: String,
    /// The scene.
    pub source: ViewSource,
    /// Base render seed of the view. It depends on the generator seed and the split, not on
    /// the family: a lamp-lit view shares its noise seeds with the rooms view of the same
    /// generator seed. The two scenes differ from the first bounce on, and no training draw
    /// pairs them, so the shared seeds correlate nothing; salting them would change every
    /// lamp-lit dataset key.
    pub seed: u64,
}

/// Size and contents of a dataset: the schema of a dataset profile file
/// (`profiles/datasets/*.toml`, [`DatasetProfile::from_toml_file`]; a field it does not know
/// is an error). (Its `Debug` form is hashed into the dataset key; a profile of the rooms
/// family prints as it did before families existed, and one without scene files as it did
/// before they existed, so that no dataset built then is rendered again.)
#[derive(Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DatasetProfile {
    /// Profile name (part of the directory name).
    pub name: String,
    /// Image width of every view.
    pub width: u32,
    /// Image height of every view.
    pub height: u32,
    /// Maximum path depth.
    pub max_depth: u32,
    /// Levels, alternatives, reference spp.
    pub layout: StoreLayout,
    /// Number of procedural training views.
    pub train_views: u32,
    /// Number of procedural validation views.
    pub validation_views: u32,
    /// Validation seeds skipped before this profile's first: validation views count down from
    /// the end of the training seeds, so a profile that skips the default profile's 8 draws
    /// further validation views that none of its views repeat (`rooms-validation`). Files
    /// written before the field existed skip none.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub validation_skip: u32,
    /// Number of procedural test views.
    pub test_views: u32,
    /// Whether the showcase scenes join the test split.
    pub showcase: bool,
    /// The generator of the procedural views (files written before families existed are
    /// [`SceneFamily::Rooms`]).
    #[serde(default)]
    pub family: SceneFamily,
    /// The user's own scene files and the views each gives (`[[scenes]]`,
    /// [`crate::scene_views::SceneViews`]), after the procedural and showcase views.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub scenes: Vec<SceneViews>,
    /// The directory relative scene files are read from: the profile file's (not part of the
    /// key, nor of the file).
    #[serde(skip)]
    pub base_dir: PathBuf,
}

impl std::fmt::Debug for DatasetProfile {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mut d = f.debug_struct("DatasetProfile");
        d.field("name", &self.name)
            .field("width", &self.width)
            .field("height", &self.height)
            .field("max_depth", &self.max_depth)
            .field("layout", &self.layout)
            .field("train_views", &self.train_views)
            .field("validation_views", &self.validation_views);
        // printed only when set, so every profile without it keeps its key
        if self.validation_skip != 0 {
            d.field("validation_skip", &self.validation_skip);
        }
        d.field("test_views", &self.test_views).field("showcase", &self.showcase);
        if self.family != SceneFamily::Rooms {
            d.field("family", &self.family);
        }
        if !self.scenes.is_empty() {
            d.field("scenes", &self.scenes);
        }
        d.finish()
    }
}

impl DatasetProfile {
    /// A few tiny views, for tests and smoke runs: the one profile built into the code
    /// (every other is a file under `profiles/datasets/`).
    pub fn tiny() -> Self {
        DatasetProfile {
            name: "tiny".into(),
            width: 32,
            height: 32,
            max_depth: 4,
            layout: StoreLayout { levels: 4, alternatives: 2, reference_spp: 64 },
            train_views: 3,
            validation_views: 1,
            validation_skip: 0,
            test_views: 2,
            showcase: false,
            family: SceneFamily::Rooms,
            scenes: Vec::new(),
            base_dir: PathBuf::new(),
        }
    }

    /// A profile built into the code by name: only `tiny`.
    pub fn builtin(name: &str) -> Option<Self> {
        (name == "tiny").then(Self::tiny)
    }

    /// Reads a dataset profile file (TOML, every field of [`DatasetProfile`]; scene files it
    /// names are relative to its directory) and checks it ([`DatasetProfile::validate`]). An
    /// unknown field, a missing one, a value out of range or a `name` other than the file's
    /// stem is an error naming the file and the field.
    pub fn from_toml_file(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| SimulatorError::io(path, e))?;
        let bad = |message: String| SimulatorError::Profile { path: path.to_path_buf(), message };
        let mut profile: DatasetProfile = toml::from_str(&text).map_err(|e| bad(e.to_string()))?;
        profile.base_dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
        let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        if profile.name != stem {
            return Err(bad(format!("name = \"{}\" must be the file's stem, \"{stem}\"", profile.name)));
        }
        profile.validate().map_err(bad)?;
        Ok(profile)
    }

    /// What is out of range, naming the field and its allowed range.
    pub fn validate(&self) -> std::result::Result<(), String> {
        if !(8..=8192).contains(&self.width) || !(8..=8192).contains(&self.height) {
            return Err(format!("width = {}, height = {}: each must be 8 to 8192", self.width, self.height));
        }
        if !(1..=64).contains(&self.max_depth) {
            return Err(format!("max_depth = {} must be 1 to 64", self.max_depth));
        }
        let l = self.layout;
        if !(1..=12).contains(&l.levels) || !(1..=8).contains(&l.alternatives) || l.reference_spp == 0 {
            return Err(format!(
                "layout: levels = {} must be 1 to 12, alternatives = {} 1 to 8, reference_spp = {} at least 1",
                l.levels, l.alternatives, l.reference_spp
            ));
        }
        let seeds = (TRAIN_SEEDS.end - TRAIN_SEEDS.start) as u64;
        if self.train_views as u64 + self.validation_skip as u64 + self.validation_views as u64 > seeds {
            return Err(format!(
                "train_views + validation_skip + validation_views = {} must be at most the generator's {seeds} training seeds",
                self.train_views as u64 + self.validation_skip as u64 + self.validation_views as u64
            ));
        }
        if self.test_views as u64 > (TEST_SEEDS.end - TEST_SEEDS.start) as u64 {
            return Err(format!(
                "test_views = {} must be at most {}",
                self.test_views,
                TEST_SEEDS.end - TEST_SEEDS.start
            ));
        }
        for entry in &self.scenes {
            entry.check()?;
        }
        let plan = self.plan();
        if plan.is_empty() {
            return Err(
                "the profile has no views (train_views, validation_views, test_views, showcase and scenes)".into()
            );
        }
        for (i, v) in plan.iter().enumerate() {
            if plan[..i].iter().any(|w| w.split == v.split && w.name == v.name) {
                return Err(format!(
                    "two views of split {} are named {} (two scene files of the same name)",
                    v.split.name(),
                    v.name
                ));
            }
        }
        Ok(())
    }

    /// Whether every view of the profile is a test view: a test set, on which networks trained
    /// on any dataset may be evaluated (the default profile's test views at another film size,
    /// say: the same scenes and cameras, only the film differs).
    pub fn is_test_set(&self) -> bool {
        self.plan().iter().all(|v| v.split == Split::Test)
    }

    /// The views of the profile, in build order. Training, validation and
    /// test views come from disjoint seed ranges of the generator:
    /// training from the start of `TRAIN_SEEDS`, validation from its end
    /// (counting down), test from the start of `TEST_SEEDS`.
    pub fn plan(&self) -> Vec<ViewPlan> {
        let mut views = Vec::new();
        let family = self.family;
        let proc = |split: Split, seed: u64| ViewPlan {
            split,
            name: match family {
                SceneFamily::Rooms => format!("proc-{seed:08}"),
                SceneFamily::LampLit => format!("lamp-{seed:08}"),
            },
            source: match family {
                SceneFamily::Rooms => ViewSource::Procedural { seed },
                _ => ViewSource::Generated { family, seed },
            },
            seed: seed.wrapping_mul(0x2545_F491_4F6C_DD1D) ^ split as u64,
        };
        for i in 0..self.train_views as u64 {
            views.push(proc(Split::Train, TRAIN_SEEDS.start + i));
        }
        for i in 0..self.validation_views as u64 {
            views.push(proc(Split::Validation, TRAIN_SEEDS.end - 1 - self.validation_skip as u64 - i));
        }
        for i in 0..self.test_views as u64 {
            views.push(proc(Split::Test, TEST_SEEDS.start + i));
        }
        if self.showcase {
            for (k, name) in showcase::showcase_names().iter().enumerate() {
                views.push(ViewPlan {
                    split: Split::Test,
                    name: format!("showcase-{name}"),
                    source: ViewSource::Showcase { name: name.to_string() },
                    seed: 0x5C0_0000 + k as u64,
                });
            }
        }
        for entry in &self.scenes {
            let path = crate::scene_views::resolve(entry, &self.base_dir);
            let stem = entry.file.file_stem().map_or_else(|| "scene".into(), |s| s.to_string_lossy().into_owned());
            for view in 0..entry.views {
                views.push(ViewPlan {
                    split: entry.split,
                    name: format!("scene-{stem}-{view:03}"),
                    source: ViewSource::SceneFile { path: path.clone(), seed: entry.seed, view, jitter: entry.jitter },
                    seed: crate::scene_views::view_seed(entry.seed ^ 0x5CE_4E5F, view) ^ entry.split as u64,
                });
            }
        }
        views
    }

    /// Samples rendered for the whole dataset.
    pub fn total_samples(&self) -> u64 {
        self.plan().len() as u64 * self.layout.samples_per_view() * self.width as u64 * self.height as u64
    }
}

fn is_zero(n: &u32) -> bool {
    *n == 0
}

/// FNV-1a over formatted text, so a scene can be hashed through `Debug`
/// without building the string.
struct Fnv(u64);

impl std::fmt::Write for Fnv {
    fn write_str(&mut self, s: &str) -> std::fmt::Result {
        for b in s.bytes() {
            self.0 = (self.0 ^ b as u64).wrapping_mul(0x100_0000_01B3);
        }
        Ok(())
    }
}

/// A stable 64-bit hash of anything printable with `Debug`.
pub fn debug_hash(value: &impl std::fmt::Debug) -> u64 {
    let mut h = Fnv(0xCBF2_9CE4_8422_2325);
    let _ = write!(h, "{value:?}");
    h.0
}

/// A fingerprint of the renderer's actual output: a hash of tiny renders of
/// the Cornell box and of a generated scene with every effect on. Any change
/// to the sampler, integrator, materials or generator that alters pixels
/// changes it, so the dataset key follows the code without anyone having to
/// remember to bump [`dasr_render::RENDERER_VERSION`].
pub fn renderer_fingerprint() -> Result<u64> {
    let on = GeneratorFlags::all_on(Lighting::Windows, 4);
    let mut h = 0u64;
    for scene in [showcase::cornell_box(), generate_scene(1, &on)] {
        let prepared = PreparedScene::new(&scene)?;
        let b = Renderer::new(&prepared, RenderSettings::new(12, 12).max_depth(6).seed(7)).render_uniform(2)?;
        h ^= debug_hash(&dasr_render::buffers::StoredBuffers(&b)).rotate_left(17);
    }
    Ok(h)
}

/// Which part of the views a build takes: views with `i % count == index`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// This shard's index, below `count`.
    pub index: u32,
    /// Number of shards.
    pub count: u32,
}

impl Shard {
    /// The whole dataset.
    pub const ALL: Shard = Shard { index: 0, count: 1 };

    /// Parses `i/n`.
    pub fn parse(text: &str) -> Option<Shard> {
        let (i, n) = text.split_once('/')?;
        let (index, count) = (i.trim().parse().ok()?, n.trim().parse().ok()?);
        (count > 0 && index < count).then_some(Shard { index, count })
    }
}

/// What a build did.
#[derive(Clone, Debug, Default)]
pub struct BuildReport {
    /// Views rendered by this run.
    pub rendered: usize,
    /// Views found complete and skipped.
    pub skipped: usize,
    /// Views found damaged or stale and rendered again.
    pub replaced: usize,
    /// Seconds spent rendering.
    pub render_seconds: f64,
    /// Bytes on disk of the views of this shard.
    pub bytes: u64,
}

/// Progress of a build, for a progress bar.
#[derive(Clone, Debug)]
pub enum BuildEvent<'a> {
    /// A view is about to be rendered (index within the shard, shard size).
    ViewStarted {
        /// The view.
        view: &'a ViewPlan,
        /// Its index within this shard.
        index: usize,
        /// Views in this shard.
        of: usize,
    },
    /// Samples rendered so far for the current view, out of its total.
    Samples(u64, u64),
    /// A view was skipped (already complete).
    Skipped(&'a ViewPlan),
    /// A view was finished.
    ViewFinished(&'a ViewPlan, f64),
}

/// A dataset on disk: a root directory and a profile.
#[derive(Clone, Debug)]
pub struct Dataset {
    /// The root under which datasets live (e.g. `data/`).
    pub root: PathBuf,
    /// The profile.
    pub profile: DatasetProfile,
    fingerprint: u64,
}

impl Dataset {
    /// A dataset of `profile` under `root` (renders the renderer fingerprint).
    pub fn new(root: impl Into<PathBuf>, profile: DatasetProfile) -> Result<Self> {
        Ok(Dataset { root: root.into(), profile, fingerprint: renderer_fingerprint()? })
    }

    /// Key of the configuration: profile settings, renderer version and the
    /// renderer's output fingerprint.
    pub fn key(&self) -> String {
        format!("{:016x}", debug_hash(&(&self.profile, dasr_render::RENDERER_VERSION, self.fingerprint)))
    }

    /// This dataset's directory.
    pub fn dir(&self) -> PathBuf {
        self.root.join(format!("{}-{}", self.profile.name, &self.key()[..12]))
    }

    /// A view's directory.
    pub fn view_dir(&self, view: &ViewPlan) -> PathBuf {
        self.dir().join(view.split.name()).join(&view.name)
    }

    /// The key recorded in a view's manifest: the dataset key and a hash of
    /// the view's scene content and seed.
    pub fn view_key(&self, view: &ViewPlan, scene: &Scene) -> String {
        format!("{}-{:016x}", self.key(), debug_hash(&(scene, view.seed)))
    }

    /// Renders every view of `shard` that is not complete. Complete views
    /// are skipped; damaged, partial or stale ones are rendered again.
    pub fn build(&self, shard: Shard, progress: &dyn Fn(BuildEvent)) -> Result<BuildReport> {
        let plan: Vec<ViewPlan> = self
            .profile
            .plan()
            .into_iter()
            .enumerate()
            .filter(|(i, _)| *i as u32 % shard.count == shard.index)
            .map(|(_, v)| v)
            .collect();
        self.build_views(&plan, progress)
    }

    /// Renders every view of `plan` (views of this dataset's plan, e.g. one split) that is
    /// not complete, exactly as [`Dataset::build`] does: a view rendered here is the same
    /// file whichever subset asked for it.
    pub fn build_views(&self, plan: &[ViewPlan], progress: &dyn Fn(BuildEvent)) -> Result<BuildReport> {
        std::fs::create_dir_all(self.dir()).map_err(|e| SimulatorError::io(self.dir(), e))?;
        let profile_json = serde_json::to_vec_pretty(&self.profile).expect("profile serialises");
        crate::store::write_atomically(&self.dir().join("profile.json"), &profile_json)?;
        let mut report = BuildReport::default();
        let p = &self.profile;
        let settings = RenderSettings::new(p.width, p.height).max_depth(p.max_depth);
        for (index, view) in plan.iter().enumerate() {
            let dir = self.view_dir(view);
            let scene = view.source.scene()?;
            let key = self.view_key(view, &scene);
            if PowerOfTwoRenders::is_complete(&dir, &key) {
                report.skipped += 1;
                progress(BuildEvent::Skipped(view));
                report.bytes += dir_bytes(&dir);
                continue;
            }
            if dir.exists() {
                report.replaced += 1;
                tracing::warn!("{}: incomplete, damaged or stale; rendering it again", dir.display());
                std::fs::remove_dir_all(&dir).map_err(|e| SimulatorError::io(&dir, e))?;
            }
            progress(BuildEvent::ViewStarted { view, index, of: plan.len() });
            let start = Instant::now();
            let prepared = PreparedScene::new(&scene)?;
            let spec =
                ViewSpec { view: format!("{}/{}", view.split.name(), view.name), config_key: key, seed: view.seed };
            let mut renders =
                render_view(&prepared, settings, p.layout, &spec, &|d, t| progress(BuildEvent::Samples(d, t)))?;
            renders.save(&dir)?;
            let secs = start.elapsed().as_secs_f64();
            report.rendered += 1;
            report.render_seconds += secs;
            report.bytes += dir_bytes(&dir);
            progress(BuildEvent::ViewFinished(view, secs));
        }
        Ok(report)
    }

    /// Loads every view of a split, verifying each; an incomplete or stale
    /// view is an error that says to run the dataset build.
    pub fn load_split(&self, split: Split) -> Result<Vec<PowerOfTwoRenders>> {
        self.profile.plan().iter().filter(|v| v.split == split).map(|v| self.load_view(v)).collect()
    }

    /// Loads one view, verifying that it is complete and current.
    pub fn load_view(&self, view: &ViewPlan) -> Result<PowerOfTwoRenders> {
        let dir = self.view_dir(view);
        let scene = view.source.scene()?;
        let key = self.view_key(view, &scene);
        let renders = PowerOfTwoRenders::load(&dir)?;
        if renders.manifest.config_key != key {
            return Err(SimulatorError::Mismatch {
                path: crate::store::manifest_path(&dir),
                message: if renders.manifest.renderer_version != dasr_render::RENDERER_VERSION {
                    format!(
                        "view was rendered by renderer {} (key {}), this is renderer {} (key {key}); run `cargo xtask \
                         dataset` again",
                        renders.manifest.renderer_version,
                        renders.manifest.config_key,
                        dasr_render::RENDERER_VERSION
                    )
                } else {
                    format!(
                        "view was rendered for key {}, this configuration is {key}; run `cargo xtask dataset` again",
                        renders.manifest.config_key
                    )
                },
            });
        }
        Ok(renders)
    }
}

fn dir_bytes(dir: &Path) -> u64 {
    std::fs::read_dir(dir).map(|rd| rd.filter_map(|e| e.ok()?.metadata().ok()).map(|m| m.len()).sum()).unwrap_or(0)
}
