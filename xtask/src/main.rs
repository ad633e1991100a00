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
    /// Count trajectories, annotations, instructions, subgoals and task types per split; list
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
    /// Time pcc-step or master-step (a training step), sim (simulator steps), policies (their
    /// memory and step) or frames (the five views rendered and encoded).
    Bench(bench::Args),
    /// Train every level of the agent from ALFRED's files into one run folder, stage by stage,
    /// resumable after a kill, ending with the time each stage took.
    TrainAgent(train_agent::Args),
    /// No download needed: train every level small on procedural episodes, then run the whole
    /// agent closed-loop on another series (SR / GC per task type, a GIF).
    Quickstart(quickstart::Args),
    /// The paper's ablations on procedural episodes: mean and std of SR and GC over seeds
    /// beside the paper's figure and direction.
    Ablations(ablations::Args),
    /// Subgoal SR against the policies' epoch (Fig. 6) and task SR against the master's epoch
    /// (Fig. 4a), on procedural episodes, as tables and SVG.
    Curves(curves::Args),
    /// Write the embedded synthetic data set as an ALFRED root (json_2.1.0/ and splits/).
    GenFixtures(quickstart::GenArgs),
    /// Render what the agent sees as a PNG: a procedural room, or a replayed ALFRED episode.
    Render(sim::RenderArgs),
    /// Score the expert planner on procedural episodes (SR / GC per task type, failures).
    Expert(sim::ExpertArgs),
    /// Write expert episodes in procedural rooms, with template language, as an ALFRED root.
    GenProcedural(sim::GenProceduralArgs),
    /// Score a per-pixel colour -> class lookup fitted on other rooms' frames (below 50% is
    /// the renderer's aim).
    RenderStats(sim::RenderStatsArgs),
    /// Compare each pickup target projected at the replayed pose with the recorded point.
    CameraCheck(sim::CameraCheckArgs),
    /// Replay a split's recorded experts in their rebuilt scenes: goals met, targets found.
    Replay(replay::Args),
    /// Train interaction policies (pickup, put, cool, heat, clean, slice, toggle, all, or flat:
    /// the flat baseline) on the experts' runs into RUN/subgoal-<type>.
    TrainSubgoal(subgoal::TrainArgs),
    /// Score interaction policies (pickup, put, cool, heat, clean, slice, toggle or all) by
    /// ALFRED's subgoal protocol: the expert's prefix, then the policy until it is done.
    EvalSubgoal(subgoal::EvalArgs),
    /// Train the navigation policy (the master) by behaviour cloning into RUN/master.
    TrainMaster(master::TrainArgs),
    /// Score the master by ALFRED's GotoLocation protocol: done within 3 actions of the
    /// expert's end pose at MANIPULATE, within 100 steps and 10 failures.
    EvalNav(master::EvalArgs),
    /// Run the whole agent closed-loop on every annotation of a split (any level replaceable
    /// by its oracle) and score it as ALFRED does; resumable, shardable.
    Eval(agent::EvalArgs),
    /// Join the episodes files of an evaluation's shards into the report of one run.
    EvalMerge(agent::MergeArgs),
    /// Replay a leaderboard file of actions (`eval --export-actseqs`) in the replicas.
    ReplayActseqs(agent::ReplayArgs),
    /// Train the learned object masker (a per-cell class segmenter) into RUN/masker.
    TrainMasker(masker::TrainArgs),
    /// Fit the masker's region classifier on trajectories the segmenter did not see.
    TrainRegions(masker::RegionArgs),
    /// Score the learned masker at the replayed experts' interactions: hits and mean IoU.
    EvalMasker(masker::EvalArgs),
    /// Pre-train the compact visual encoder on rendered expert frames into RUN/encoder.
    TrainEncoder(vision::TrainArgs),
    /// Score a pre-trained encoder: its auxiliary task and a linear probe on its features.
    EvalEncoder(vision::EvalArgs),
    /// Encode the five views of every state of a split's experts into a resumable cache.
    Features(vision::FeaturesArgs),
    /// Draw the training curves of a run's components into COMPONENT/curves.svg.
    Plot(plot::Args),
}

fn main() -> anyhow::Result<()> {
    keep_freed_memory();
    match Cli::parse().command {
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
