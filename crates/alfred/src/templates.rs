//! Template language for hacr's generated episodes: object phrases with synonyms, several
//! phrasings per subgoal type, and goal sentences per task type. Every sentence is written for
//! hacr; nothing is copied from ALFRED's annotations. Used by the synthetic set here and by the
//! simulator's procedural episodes.

use hacr_types::{SeededRng, TaskType};

/// A spoken name for a class: a synonym drawn from `rng` where the class has several, else its
/// name split into lower-case words (`SoapBottle` gives "soap bottle").
pub fn phrase(class: &str, rng: &mut SeededRng) -> String {
    let options: &[&str] = match class {
        "CounterTop" => &["counter", "kitchen counter", "countertop", "counter top"],
        "DiningTable" => &["table", "dining table", "kitchen table"],
        "SideTable" => &["side table", "end table", "small table"],
        "CoffeeTable" => &["coffee table", "low table"],
        "SinkBasin" => &["sink", "sink basin", "basin"],
        "BathtubBasin" => &["bathtub", "tub"],
        "StoveBurner" => &["stove", "burner", "stove top"],
        "GarbageCan" => &["trash can", "garbage can", "bin"],
        "Fridge" => &["fridge", "refrigerator"],
        "Microwave" => &["microwave", "microwave oven"],
        "CellPhone" => &["phone", "cell phone", "cellphone"],
        "RemoteControl" => &["remote", "remote control", "tv remote"],
        "KeyChain" => &["keys", "key chain", "keychain"],
        "ButterKnife" => &["butter knife", "dull knife"],
        "DishSponge" => &["sponge", "dish sponge"],
        "DeskLamp" => &["desk lamp", "lamp"],
        "FloorLamp" => &["floor lamp", "tall lamp"],
        "ArmChair" => &["arm chair", "armchair", "chair"],
        _ => &[],
    };
    if options.is_empty() {
        let mut words = String::new();
        for (i, c) in class.chars().enumerate() {
            if i > 0 && c.is_uppercase() {
                words.push(' ');
            }
            words.extend(c.to_lowercase());
        }
        words
    } else {
        options[rng.below(options.len())].to_string()
    }
}

/// One of `items`, drawn from `rng`.
pub fn pick<'a>(rng: &mut SeededRng, items: &[&'a str]) -> &'a str {
    items[rng.below(items.len())]
}

/// `template` with each placeholder replaced by its value.
pub fn fill(template: &str, values: &[(&str, &str)]) -> String {
    let mut s = template.to_string();
    for (k, v) in values {
        s = s.replace(k, v);
    }
    s
}

/// Four phrasings of walking to `place`.
pub fn goto_text(rng: &mut SeededRng, place: &str) -> Vec<String> {
    let templates = [
        "Walk to the {p}.",
        "Turn around and go to the {p}.",
        "Head over to the {p} on your left.",
        "Go straight ahead to the {p}.",
        "Turn right and walk up to the {p}.",
        "Move across the room to the {p}.",
        "Take a few steps to the {p} in front of you.",
        "Turn left, then walk forward to reach the {p}.",
    ];
    (0..4)
        .map(|_| fill(pick(rng, &templates), &[("{p}", &phrase(place, rng))]))
        .collect()
}

/// Four phrasings of picking `object` up from `from`.
pub fn pickup_text(rng: &mut SeededRng, object: &str, from: &str) -> Vec<String> {
    let templates = [
        "Pick up the {o}.",
        "Grab the {o} from the {r}.",
        "Take the {o} off the {r}.",
        "Lift the {o} up.",
        "Pick the {o} up from the {r}.",
        "Remove the {o} from the {r}.",
    ];
    (0..4)
        .map(|_| {
            fill(
                pick(rng, &templates),
                &[("{o}", &phrase(object, rng)), ("{r}", &phrase(from, rng))],
            )
        })
        .collect()
}

/// Four phrasings of putting `object` in or on `into`.
pub fn put_text(rng: &mut SeededRng, object: &str, into: &str) -> Vec<String> {
    let templates = [
        "Put the {o} on the {r}.",
        "Place the {o} in the {r}.",
        "Set the {o} down on the {r}.",
        "Drop the {o} into the {r}.",
        "Leave the {o} on the {r}.",
        "Open the {r}, put the {o} inside and close it.",
    ];
    (0..4)
        .map(|_| {
            fill(
                pick(rng, &templates),
                &[("{o}", &phrase(object, rng)), ("{r}", &phrase(into, rng))],
            )
        })
        .collect()
}

/// Four sentences from `templates`, with `{o}` filled by phrases for `object`.
pub fn special_text(rng: &mut SeededRng, templates: &[&str], object: &str) -> Vec<String> {
    (0..4)
        .map(|_| fill(pick(rng, templates), &[("{o}", &phrase(object, rng))]))
        .collect()
}

/// Phrasings of slicing (`{o}` is the object).
pub const SLICE: &[&str] = &[
    "Slice the {o}.",
    "Cut the {o} into slices with the knife.",
    "Use the knife to cut up the {o}.",
];

/// Phrasings of heating in the microwave.
pub const HEAT: &[&str] = &[
    "Heat the {o} in the microwave.",
    "Warm the {o} up in the microwave, then take it out.",
    "Cook the {o} in the microwave and remove it.",
];

/// Phrasings of cooling in the fridge.
pub const COOL: &[&str] = &[
    "Chill the {o} in the fridge.",
    "Put the {o} in the refrigerator to cool it, then take it out.",
    "Cool the {o} down in the fridge.",
];

/// Phrasings of rinsing in the sink.
pub const CLEAN: &[&str] = &[
    "Rinse the {o} in the sink.",
    "Wash the {o} off under the faucet.",
    "Clean the {o} in the sink, then pick it back up.",
];

/// Phrasings of switching a lamp on (`{o}` is the lamp).
pub const TOGGLE: &[&str] = &[
    "Turn on the {o}.",
    "Switch the {o} on.",
    "Turn the {o} on to look at it.",
];

/// Goal-sentence templates of a task type: `{o}` object, `{r}` receptacle, `{m}` container.
pub fn goal_templates(task_type: TaskType) -> &'static [&'static str] {
    match task_type {
        TaskType::PickAndPlaceSimple => &["Put a {o} on the {r}.", "Move the {o} to the {r}."],
        TaskType::PickTwoObjAndPlace => {
            &["Put two {o}s on the {r}.", "Place both {o}s in the {r}."]
        }
        TaskType::LookAtObjInLight => &[
            "Look at the {o} under the lamp.",
            "Examine a {o} by the light.",
        ],
        TaskType::PickCleanThenPlace => &[
            "Put a clean {o} on the {r}.",
            "Wash a {o} and put it in the {r}.",
        ],
        TaskType::PickHeatThenPlace => &[
            "Put a hot {o} on the {r}.",
            "Heat a {o} and place it in the {r}.",
        ],
        TaskType::PickCoolThenPlace => &[
            "Put a cold {o} on the {r}.",
            "Chill a {o} and put it in the {r}.",
        ],
        TaskType::PickAndPlaceWithMovableRecep => &[
            "Put a {o} in a {m} on the {r}.",
            "Move a {m} holding a {o} to the {r}.",
        ],
    }
}
