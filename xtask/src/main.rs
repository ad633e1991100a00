//! The hacr command line: `cargo xtask <command> --help` explains each command.

mod ablations;
mod agent;
mod bench;
mod common;
mod curves;
mod data_stats;
mod language;
mod masker;
mod master;
mod plot;
mod quickstart;
mod replay;
mod sim;
mod subgoal;
mod train_agent;
mod vision;

use clap::{Parser, Subcommand};
use hacr_experiments::LanguageKind;

/// hacr: a hierarchical agent for ALFRED-style instruction following.
///
/// Commands that read ALFRED take `--alfred DIR` (a folder with json_2.1.0/ and optionally
/// splits/oct21.json) or the ALFRED_ROOT environment variable. Language commands given neither
/// use the embedded synthetic data set (template language written for hacr) and say so.
#[derive(Debug, Parser)]
#[command(name = "cargo xtask", version, about, long_about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Count trajectories, annotations, instructions, subgoals and task types per split, list
    /// files with problems and split-file entries whose file is absent.
    DataStats(data_stats::Args),
    /// Train the policy composition controller (instruction -> subgoal type) into RUN/pcc.
    TrainPcc(language::TrainArgs),
    /// Score a trained PCC on a split: accuracy, exact-plan accuracy, per-class metrics.
    EvalPcc(language::EvalArgs),
    /// Train the object encoding module (subtask text -> target object class) into RUN/oem.
    TrainOem(language::TrainArgs),
    /// Score a trained OEM on a split: accuracy, per-class metrics, confusion pairs.
    EvalOem(language::EvalArgs),
    /// Time one thing: a paper-sized PCC training step (pcc-step), simulator steps with a
    /// render each (sim), the interaction policies' memory and step (policies), a master
    /// training step (master-step) or the five views rendered and encoded (frames).
    Bench(bench::Args),
    /// Train every level of the agent from ALFRED's files into one run folder, stage by stage
    /// (PCC, OEM, encoder, masker, master, the seven policies; --flat adds the flat baseline),
    /// resumable after a kill, ending with the time each stage took.
    TrainAgent(train_agent::Args),
    /// No download needed: train every level small on procedural episodes, then run the whole
    /// agent closed-loop on another series and print its SR / GC per task type and a GIF.
    Quickstart(quickstart::Args),
    /// The paper's ablations on procedural episodes: each variant from the full agent per
    /// seed, mean and std of SR and GC beside the paper's figure and direction.
    Ablations(ablations::Args),
    /// Subgoal SR of the seven policies against their epoch (Fig. 6) and task SR of the whole
    /// agent against the master's epoch (Fig. 4a), on procedural episodes, as tables and SVG.
    Curves(curves::Args),
    /// Write the embedded synthetic data set as an ALFRED root (json_2.1.0/ and splits/).
    GenFixtures(quickstart::GenArgs),
    /// Render what the agent sees as a PNG (and its panoramic views): a procedural kitchen,
    /// living-room, bedroom or bathroom, or a replayed ALFRED episode's replica.
    Render(sim::RenderArgs),
    /// Run the expert planner on procedural episodes and score its trajectories (SR / GC per
    /// task type, and why the rest failed).
    Expert(sim::ExpertArgs),
    /// Write expert episodes in procedural rooms, with template language, as an ALFRED root
    /// that every other command reads like ALFRED's own files.
    GenProcedural(sim::GenProceduralArgs),
    /// Fit a per-pixel colour -> class lookup on frames of some rooms and report its accuracy on
    /// the object pixels of other rooms (the renderer should keep it below 50%).
    RenderStats(sim::RenderStatsArgs),
    /// Project each pickup target at the replayed pose and report the pixel distance to the
    /// recorded point (median and 90th percentile).
    CameraCheck(sim::CameraCheckArgs),
    /// Replay each recorded expert of a split in its rebuilt ALFRED scene and report how many
    /// episodes end with every goal condition met and how many interactions found their target.
    Replay(replay::Args),
    /// Train interaction policies (pickup, put, cool, heat, clean, slice, toggle, all seven, or
    /// flat: the flat baseline) on the experts' runs into RUN/subgoal-<type>.
    TrainSubgoal(subgoal::TrainArgs),
    /// Score interaction policies (pickup, put, cool, heat, clean, slice, toggle or all) by
    /// ALFRED's subgoal protocol: the expert's prefix replayed, then the policy until the
    /// subgoal's condition holds, STOP, its cap or 10 failures.
    EvalSubgoal(subgoal::EvalArgs),
    /// Train the navigation policy (the master) by behaviour cloning on the experts'
    /// navigation, MANIPULATE after each GotoLocation, into RUN/master.
    TrainMaster(master::TrainArgs),
    /// Score the master by ALFRED's GotoLocation subgoal protocol: the expert's prefix
    /// replayed, then the master (with loop escape and obstruction evasion) until MANIPULATE,
    /// 100 steps or 10 failures; done when within 3 actions of the expert's end pose.
    EvalNav(master::EvalArgs),
    /// Run the whole agent closed-loop on every annotation of a split (PCC, OEM, master with
    /// loop escape, interaction policies, masker; any of pcc, oem, nav, interactions, masks
    /// replaceable by its oracle) and score it as ALFRED does: SR, GC, PLW per task type, end
    /// reasons; resumable, shardable.
    Eval(agent::EvalArgs),
    /// Join the episodes files of an evaluation's shards into the report of one run.
    EvalMerge(agent::MergeArgs),
    /// Replay a leaderboard file of actions (ALFRED's format, as `eval --export-actseqs`
    /// writes it) in the replicas and score it by the goal conditions.
    ReplayActseqs(agent::ReplayArgs),
    /// Train the learned object masker (a per-cell class segmenter) on frames of the replayed
    /// experts' interactions into RUN/masker.
    TrainMasker(masker::TrainArgs),
    /// Fit the masker's second stage, a classifier of the segmenter's region proposals, on
    /// frames of trajectories the segmenter was not trained on, into RUN/masker-regions.
    TrainRegions(masker::RegionArgs),
    /// Score the learned masker at the replayed experts' interactions: how often its mask for
    /// the target's class, chosen and resolved by ALFRED's rules, hits the target; mean IoU.
    EvalMasker(masker::EvalArgs),
    /// Pre-train the compact visual encoder on the per-cell class occupancy of rendered expert
    /// frames (replicas and procedural rooms) into RUN/encoder, and score it on held-out frames.
    TrainEncoder(vision::TrainArgs),
    /// Score a pre-trained encoder on held-out frames (auxiliary task) and fit a linear probe on
    /// its frozen features: is the OEM's target class in view?
    EvalEncoder(vision::EvalArgs),
    /// Encode the five panoramic views of every state of a split's expert trajectories into a
    /// resumable safetensors cache (u8 or f16); prints frames, size and time.
    Features(vision::FeaturesArgs),
    /// Draw the training curves of a run's components (the epochs each records in its
    /// train_state.json) into COMPONENT/curves.svg; the training commands draw them too.
    Plot(plot::Args),
}

fn main() -> anyhow::Result<()> {
    keep_freed_memory();
    let cli = Cli::parse();
    match cli.command {
        Command::DataStats(args) => data_stats::run(args),
        Command::TrainPcc(args) => language::train(LanguageKind::Pcc, args),
        Command::EvalPcc(args) => language::eval(LanguageKind::Pcc, args),
        Command::TrainOem(args) => language::train(LanguageKind::Oem, args),
        Command::EvalOem(args) => language::eval(LanguageKind::Oem, args),
        Command::Bench(args) => bench::run(args),
        Command::TrainAgent(args) => train_agent::run(args),
        Command::Quickstart(args) => quickstart::run(args),
        Command::Ablations(args) => ablations::run(args),
        Command::Curves(args) => curves::run(args),
        Command::GenFixtures(args) => quickstart::generate(args),
        Command::Render(args) => sim::render_command(args),
        Command::Expert(args) => sim::expert_command(args),
        Command::GenProcedural(args) => sim::gen_procedural(args),
        Command::RenderStats(args) => sim::render_stats(args),
        Command::CameraCheck(args) => sim::camera_check(args),
        Command::Replay(args) => replay::run(args),
        Command::TrainSubgoal(args) => subgoal::train(args),
        Command::EvalSubgoal(args) => subgoal::eval(args),
        Command::TrainMaster(args) => master::train(args),
        Command::EvalNav(args) => master::eval(args),
        Command::Eval(args) => agent::eval(args),
        Command::EvalMerge(args) => agent::merge(args),
        Command::ReplayActseqs(args) => agent::replay(args),
        Command::TrainMasker(args) => masker::train(args),
        Command::TrainRegions(args) => masker::train_regions(args),
        Command::EvalMasker(args) => masker::eval(args),
        Command::TrainEncoder(args) => vision::train(args),
        Command::EvalEncoder(args) => vision::eval(args),
        Command::Features(args) => vision::features(args),
        Command::Plot(args) => plot::run(args),
    }
}

/// Training frees and reallocates tens of megabytes every step. glibc serves blocks that large
/// with `mmap` and returns them on free, so every step would page-fault its memory in again
/// (about an eighth of a PCC step in a profile). Keeping freed memory in the heap avoids that.
fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes allocator thresholds; it is called before any other thread
    // exists.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 1 << 30);
        libc::mallopt(libc::M_TRIM_THRESHOLD, i32::MAX);
    }
}
