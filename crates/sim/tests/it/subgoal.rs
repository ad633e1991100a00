//! Subgoal conditions: unmet when an interaction subgoal starts, met once the expert's run of it
//! is done, in procedural episodes solved by the expert planner.

use hacr_sim::{procedural_episode, run_expert, ObjectHandle, SubgoalCondition};
use hacr_types::{InteractionTarget, LowAction, SubgoalKind};

#[test]
fn each_interaction_subgoal_is_unmet_at_its_start_and_met_after_the_experts_run() {
    let mut checked = std::collections::BTreeMap::<SubgoalKind, usize>::new();
    for index in 0..40 {
        let Some(episode) = procedural_episode(3, index) else {
            continue;
        };
        let mut planned = episode.world.clone();
        let Ok(expert) = run_expert(&mut planned, &episode.task) else {
            continue;
        };
        let mut world = episode.world.clone();
        let mut i = 0;
        while i < expert.actions.len() {
            let subgoal = expert.actions[i].0;
            let kind = episode.task.plan[subgoal].kind();
            let end = (i..expert.actions.len())
                .find(|&j| expert.actions[j].0 != subgoal)
                .unwrap_or(expert.actions.len());
            let start = world.clone();
            let mut run: Vec<(LowAction, Option<ObjectHandle>)> = Vec::new();
            for (_, action) in &expert.actions[i..end] {
                let target = match &action.target {
                    Some(InteractionTarget::ObjectId(id)) => world.find(id),
                    _ => None,
                };
                run.push((action.kind, target));
                world.step(action).unwrap();
            }
            if kind.is_interaction() {
                let condition = SubgoalCondition::from_expert(kind, &start, &run).unwrap();
                assert!(
                    !condition.holds(&start),
                    "episode {index} subgoal {subgoal} {kind:?} holds at its start"
                );
                assert!(
                    condition.holds(&world),
                    "episode {index} subgoal {subgoal} {kind:?} unmet after the run"
                );
                *checked.entry(kind).or_default() += 1;
            } else {
                assert!(SubgoalCondition::from_expert(kind, &start, &run).is_err());
            }
            i = end;
        }
    }
    for kind in [
        SubgoalKind::Pickup,
        SubgoalKind::Put,
        SubgoalKind::Heat,
        SubgoalKind::Cool,
        SubgoalKind::Clean,
    ] {
        assert!(
            checked.get(&kind).copied().unwrap_or(0) > 0,
            "no {kind:?} checked: {checked:?}"
        );
    }
}
