//! The Foxglove layout in `foxglove/zeroslack-layout.json` matches the log: every panel in the
//! layout tree is configured (and every configured panel is placed) and titled with Foxglove's
//! `foxglovePanelTitle` key, and every message path
//! names a channel of the log and a field of that channel's schema (array indices in range).
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::panic
)]

use host_cli::log::Topic;
use host_cli::log::foxglove::{BASE_FRAME, TIP_MEASURED_FRAME, TIP_MODEL_FRAME};
use serde_json::Value;

fn layout() -> Value {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../foxglove/zeroslack-layout.json"
    );
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn panels_in(tree: &Value, out: &mut Vec<String>) {
    match tree {
        Value::String(id) => out.push(id.clone()),
        Value::Object(node) => {
            assert!(
                matches!(node["direction"].as_str(), Some("row" | "column")),
                "{node:?}"
            );
            panels_in(&node["first"], out);
            panels_in(&node["second"], out);
        }
        other => panic!("bad layout node {other}"),
    }
}

/// Checks `/topic.field[i]` against the log's schemas; returns the topic.
fn check_path(path: &str) -> Topic {
    let topic = Topic::ALL
        .into_iter()
        .filter(|t| path == t.name() || path.starts_with(&format!("{}.", t.name())))
        .max_by_key(|t| t.name().len())
        .unwrap_or_else(|| panic!("{path}: no such channel"));
    let rest = &path[topic.name().len()..];
    if rest.is_empty() {
        return topic;
    }
    let field = rest.strip_prefix('.').unwrap();
    let (name, index) = match field.split_once('[') {
        Some((n, i)) => (n, Some(i.trim_end_matches(']').parse::<u64>().unwrap())),
        None => (field, None),
    };
    let schema = topic
        .json_schema()
        .unwrap_or_else(|| panic!("{path}: fields of {} are not plotted", topic.schema_name()));
    let prop = &schema["properties"][name];
    assert!(
        prop.is_object(),
        "{path}: {} has no field {name}",
        topic.schema_name()
    );
    if let Some(i) = index {
        assert_eq!(prop["type"], "array", "{path}: {name} is not a list");
        // Fixed-length lists say so; per-tendon lists hold 4 entries on the paper's robot.
        let len = prop["maxItems"]
            .as_u64()
            .unwrap_or(host_cli::log::synthetic::SyntheticRun::default().tendons as u64);
        assert!(i < len, "{path}: index {i} past {len}");
    } else {
        assert!(
            matches!(
                prop["type"].as_str(),
                Some("number" | "string" | "integer" | "boolean")
            ),
            "{path}: {name} is not a scalar"
        );
    }
    topic
}

#[test]
fn every_panel_is_placed_and_configured() {
    let l = layout();
    let mut placed = Vec::new();
    panels_in(&l["layout"], &mut placed);
    let mut configured: Vec<String> = l["configById"]
        .as_object()
        .unwrap()
        .keys()
        .cloned()
        .collect();
    placed.sort();
    configured.sort();
    assert_eq!(placed, configured);
    for id in &placed {
        let kind = id.split('!').next().unwrap();
        assert!(
            ["Plot", "3D", "StateTransitions", "RawMessages", "RosOut"].contains(&kind),
            "{id}: unexpected panel type"
        );
        // Foxglove's key for a panel's title; a `title` key is ignored by Foxglove.
        let cfg = &l["configById"][id];
        assert!(
            cfg["foxglovePanelTitle"]
                .as_str()
                .is_some_and(|t| !t.is_empty()),
            "{id}: no foxglovePanelTitle"
        );
        assert!(
            cfg.get("title").is_none(),
            "{id}: `title` is not Foxglove's key"
        );
    }
}

#[test]
fn every_message_path_names_a_logged_field() {
    let l = layout();
    let mut checked = 0;
    for (id, cfg) in l["configById"].as_object().unwrap() {
        if let Some(paths) = cfg.get("paths").and_then(Value::as_array) {
            assert!(!paths.is_empty(), "{id}");
            for p in paths {
                check_path(p["value"].as_str().unwrap());
                assert_eq!(
                    p["timestampMethod"], "receiveTime",
                    "{id}: plot on log time"
                );
                checked += 1;
            }
        }
        if let Some(topic) = cfg.get("topicPath").and_then(Value::as_str) {
            check_path(topic);
            checked += 1;
        }
        // Foxglove's Log panel (`RosOut`) reads a `foxglove.Log` channel.
        if let Some(topic) = cfg.get("topicToRender").and_then(Value::as_str) {
            assert_eq!(
                check_path(topic).schema_name(),
                "foxglove.Log",
                "{id}: {topic}"
            );
            checked += 1;
        }
        if let Some(topics) = cfg.get("topics").and_then(Value::as_object) {
            for t in topics.keys() {
                let topic = check_path(t);
                assert!(topic.schema_name().starts_with("foxglove."), "{id}: {t}");
                checked += 1;
            }
            let frames = [BASE_FRAME, TIP_MEASURED_FRAME, TIP_MODEL_FRAME];
            for f in cfg["transforms"].as_object().unwrap().keys() {
                let name = f.strip_prefix("frame:").unwrap();
                assert!(frames.contains(&name), "{id}: unknown frame {name}");
            }
            assert_eq!(cfg["followTf"], BASE_FRAME);
        }
    }
    assert!(checked >= 25, "only {checked} paths");
    // The plots the issue asks for.
    let text = l.to_string();
    for needle in [
        "/target.desired_ap_deg",
        "/tip/measured.ap_deg",
        "/motors.position_mm[0]",
        "/tendons.tension_n[3]",
        "/scene",
        "/board/log",
    ] {
        assert!(text.contains(needle), "{needle}");
    }
}
