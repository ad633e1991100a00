//! The recipe `train-agent` starts from, and changes to an [`AgentRecipe`] one field at a time,
//! as `train-agent --set STAGE.FIELD=VALUE` gives them: each names a field by its path in the
//! recipe's JSON form.

use hacr_orchestrator::OrchestratorError;

use crate::{AgentData, AgentRecipe};

/// Epochs of the flat baseline `train-agent --flat` adds.
const FLAT_EPOCHS: usize = 3;

impl AgentRecipe {
    /// The recipe `train-agent` starts from: the [`tiny`](AgentRecipe::tiny) stages with
    /// `tiny`, else [`alfred`](AgentRecipe::alfred)'s; with `flat`, the flat baseline too, over
    /// the policies' trajectories for 3 epochs.
    pub fn chosen(tiny: bool, flat: bool) -> AgentRecipe {
        let recipe = match tiny {
            true => AgentRecipe::tiny(),
            false => AgentRecipe::alfred(),
        };
        match flat {
            true => {
                let trajectories = recipe.policies.level.trajectories;
                recipe.with_flat(trajectories, FLAT_EPOCHS)
            }
            false => recipe,
        }
    }

    /// The recipe with `sets` applied in order, each `path=value` setting the field at `path`
    /// (keys joined by dots, e.g. `master.epochs` or `policies.sizes.hidden`) to the value read
    /// as JSON, else as a string. A setting without `=`, a path the recipe does not have and a
    /// value of the wrong type are refused, naming the setting.
    pub fn with_sets(self, sets: &[String]) -> Result<AgentRecipe, OrchestratorError> {
        hacr_types::with_settings(self, sets, "--set").map_err(|e| {
            OrchestratorError::Config(format!("{e} (--show-recipe lists the recipe's fields)"))
        })
    }
}

impl AgentData {
    /// The data of [`AgentRecipe::tiny`]: procedural series 1, the language levels learning the
    /// template language of 30 of its episodes.
    pub fn tiny() -> AgentData {
        AgentData::Procedural {
            series: 1,
            language_episodes: 30,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sets(list: &[&str]) -> Vec<String> {
        list.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn sets_change_the_fields_they_name() {
        let recipe = AgentRecipe::tiny();
        let changed = (recipe.clone())
            .with_sets(&sets(&[
                "master.epochs=6",
                "policies.sizes.hidden=24",
                "policies.memory=true",
                "policies.plan_object=false",
                "dagger.goal=interactable",
            ]))
            .unwrap();
        assert_eq!(changed.master.epochs, 6);
        assert_eq!(changed.policies.level.sizes.hidden, 24);
        assert!(changed.policies.memory && !changed.policies.perturbed);
        assert!(recipe.policies.plan_object && !changed.policies.plan_object);
        assert_eq!(
            changed.dagger.rounds.goal,
            hacr_episodes::dagger::DaggerGoal::Interactable
        );
        assert_eq!(changed.encoder, recipe.encoder);
        assert_eq!(recipe.clone().with_sets(&[]).unwrap(), recipe);
    }

    #[test]
    fn the_chosen_recipe_adds_the_flat_baseline_when_asked() {
        assert_eq!(AgentRecipe::chosen(false, false), AgentRecipe::alfred());
        let tiny = AgentRecipe::chosen(true, true);
        let flat = tiny.flat.expect("a flat stage");
        assert_eq!(
            flat.trajectories,
            AgentRecipe::tiny().policies.level.trajectories
        );
        assert_eq!(
            (flat.epochs, flat.sizes),
            (3, AgentRecipe::tiny().policies.level.sizes)
        );
        assert_eq!(tiny.master, AgentRecipe::tiny().master);
    }

    #[test]
    fn bad_sets_are_refused_by_name() {
        let refused = |set: &str| {
            let e = AgentRecipe::tiny().with_sets(&sets(&[set])).unwrap_err();
            e.to_string()
        };
        assert!(refused("master.epochs").starts_with(r#"--set "master.epochs": give FIELD=VALUE"#));
        assert!(refused("master.speed=2").contains(r#"no field "master.speed""#));
        assert!(refused("master.epochs=many").starts_with("--set: a value of the wrong type"));
    }
}
