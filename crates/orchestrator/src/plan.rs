//! Plans: the grammar every executable plan keeps (hacr-model.md §14), and the most probable
//! plan that keeps it, given each instruction's subgoal probabilities.

use hacr_types::SubgoalKind;

/// Why a plan cannot be executed, or `Ok` when it keeps the grammar: it starts with
/// GotoLocation, every GotoLocation is followed by at least one interaction, and it ends with an
/// interaction (so every subtask has something to manipulate).
pub fn check_plan(plan: &[SubgoalKind]) -> Result<(), String> {
    let Some(first) = plan.first() else {
        return Err("the plan is empty".into());
    };
    if *first != SubgoalKind::Goto {
        return Err(format!(
            "the plan starts with {} instead of GotoLocation",
            first.alfred_name()
        ));
    }
    if let Some(i) = plan.iter().position(|&k| k == SubgoalKind::NoOp) {
        return Err(format!("item {i} is NoOp"));
    }
    if let Some(i) = plan
        .windows(2)
        .position(|w| w[0] == SubgoalKind::Goto && w[1] == SubgoalKind::Goto)
    {
        return Err(format!("GotoLocation at item {i} is followed by another"));
    }
    if plan.last() == Some(&SubgoalKind::Goto) {
        return Err("the plan ends with GotoLocation".into());
    }
    Ok(())
}

/// The labels of the best plan under the grammar of [`check_plan`]: `probabilities[i]` holds
/// instruction `i`'s probability of each type of [`SubgoalKind::PREDICTED`]; the plan maximises
/// the sum of the log-probabilities of its labels (Viterbi over "the last item was a
/// GotoLocation or not"). `None` when no plan of that length keeps the grammar (fewer than two
/// instructions).
pub fn constrained_plan(probabilities: &[Vec<f32>]) -> Option<Vec<SubgoalKind>> {
    let n = probabilities.len();
    if n < 2 {
        return None;
    }
    let log = |p: f32| f64::from(p.max(1e-30)).ln();
    // The best interaction of each instruction and its log-probability.
    let best_interaction: Vec<(SubgoalKind, f64)> = probabilities
        .iter()
        .map(|row| {
            SubgoalKind::PREDICTED
                .iter()
                .enumerate()
                .filter(|(_, k)| **k != SubgoalKind::Goto)
                .map(|(c, k)| (*k, log(row.get(c).copied().unwrap_or(0.0))))
                .fold((SubgoalKind::Pickup, f64::NEG_INFINITY), |a, b| {
                    if b.1 > a.1 {
                        b
                    } else {
                        a
                    }
                })
        })
        .collect();
    let goto = |i: usize| log(probabilities[i].first().copied().unwrap_or(0.0));
    // score[i] = (ends with GotoLocation, ends with an interaction); back[i] = the state of
    // item i - 1 the interaction came from (true: GotoLocation).
    let mut score = vec![(f64::NEG_INFINITY, f64::NEG_INFINITY); n];
    let mut back = vec![false; n];
    score[0] = (goto(0), f64::NEG_INFINITY);
    for i in 1..n {
        let (g, x) = score[i - 1];
        let from_goto = g >= x;
        score[i] = (x + goto(i), g.max(x) + best_interaction[i].1);
        back[i] = from_goto;
    }
    if !score[n - 1].1.is_finite() {
        return None;
    }
    let mut plan = vec![SubgoalKind::Goto; n];
    let mut is_goto = false;
    for i in (0..n).rev() {
        if is_goto {
            plan[i] = SubgoalKind::Goto;
            // A GotoLocation's predecessor is an interaction (or it is the first item).
            is_goto = false;
        } else {
            plan[i] = best_interaction[i].0;
            is_goto = back[i];
        }
    }
    Some(plan)
}
