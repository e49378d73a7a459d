//! The README's configuration blocks are what the code does: each ` ```toml ` block of its
//! "Configuration" section opens with `# train <task> --config FILE`, is a configuration that
//! task accepts, and changes none of the task's defaults on its default preset.

use knotfly_envs::replanner::ReplannerPreset;
use knotfly_envs::tracker::TrackerPreset;
use knotfly_training::config::TrainConfig;
use knotfly_training::replanner::{ForestOverrides, ReplannerTask};
use knotfly_training::task::Task;
use knotfly_training::tracker::TrackerTask;

/// The TOML blocks of the README's "Configuration" section, with the task each names.
fn blocks() -> Vec<(String, String)> {
    let readme = include_str!("../../README.md");
    let start = readme
        .find("## Configuration\n")
        .expect("README has a Configuration section");
    let section = &readme[start + 3..];
    let section = &section[..section.find("\n## ").unwrap_or(section.len())];
    section
        .split("```toml\n")
        .skip(1)
        .map(|rest| {
            let block = &rest[..rest.find("```").expect("a closed block")];
            let first = block.lines().next().unwrap_or_default();
            let task = first
                .strip_prefix("# train ")
                .and_then(|t| t.split_whitespace().next())
                .unwrap_or_else(|| panic!("a block opens with `# train <task>`: {first}"));
            (task.to_string(), block.to_string())
        })
        .collect()
}

#[test]
fn the_readme_configuration_blocks_are_the_defaults() {
    let blocks = blocks();
    let tasks: Vec<&str> = blocks.iter().map(|(t, _)| t.as_str()).collect();
    assert_eq!(tasks, ["replanner", "tracker"]);
    for (task, block) in &blocks {
        match task.as_str() {
            "replanner" => {
                let defaults = ReplannerTask.defaults(ReplannerPreset::Default);
                let mut config = TrainConfig::from_toml(&defaults, block).unwrap();
                // The forest's lengths are the preset world's.
                let world = ReplannerPreset::Default.config();
                let mut forest = world.forest.clone();
                config.env.replanner_forest.apply(&mut forest);
                assert_eq!(forest, world.forest, "README's [env.replanner_forest]");
                config.env.replanner_forest = ForestOverrides::default();
                assert_eq!(config, defaults, "README's replanner block");
            }
            "tracker" => {
                let defaults = TrackerTask.defaults(TrackerPreset::Default);
                let config = TrainConfig::from_toml(&defaults, block).unwrap();
                assert_eq!(config, defaults, "README's tracker block");
            }
            other => panic!("README names a task the test does not know: {other}"),
        }
    }
}
