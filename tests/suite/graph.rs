//! The service graph as data: its consistency, the wire form of its samples, the topic table
//! of docs/interfaces.md, and the layering the crates and modules keep.

use it2track_types::graph::{
    participants, publishers, subscribers, subscribers_among, Sample, Service, Topic, Wakes,
};
use it2track_types::messages::PoseMsg;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

#[test]
fn every_topic_has_a_publisher_and_a_subscriber() {
    for topic in Topic::ALL {
        assert!(publishers(topic).count() > 0, "{topic:?}");
        assert!(subscribers(topic) > 0, "{topic:?}");
    }
    assert_eq!(subscribers(Topic::Tick), 6);
    assert_eq!(subscribers(Topic::Wheels), 2);
    // Without the optional estimator, nobody is left waiting for its subscriptions.
    let required: Vec<Service> = Service::ALL
        .into_iter()
        .filter(|s| !s.wiring().optional)
        .collect();
    assert_eq!(required.len(), 5);
    assert_eq!(subscribers_among(Topic::MeasuredPose, &required), 2);
    assert_eq!(subscribers_among(Topic::MeasuredPose, &Service::ALL), 3);
    // A transport may read the episode input only when a reset or join tick came: the tick
    // input is read first.
    for w in participants() {
        let at = |topic| w.subscribes.iter().position(|i| i.topic == topic);
        if let Some(episode) = at(Topic::Episode) {
            assert!(at(Topic::Tick).is_some_and(|t| t < episode), "{}", w.name);
        }
    }
    // Every participant is woken by something.
    for w in participants() {
        assert!(
            w.subscribes.iter().any(|i| i.wakes == Wakes::Always),
            "{} never wakes",
            w.name
        );
    }
}

#[test]
fn samples_travel_as_their_bytes() {
    let sample = Sample::Pose(PoseMsg {
        episode: 3,
        tick: 7,
        pose: it2track_types::Pose {
            x: 1.5,
            y: -2.0,
            theta: 0.25,
        },
    });
    let bytes = sample.bytes().to_vec();
    assert_eq!(bytes.len(), 40);
    assert_eq!(&bytes[..8], &3u64.to_le_bytes());
    assert_eq!(&bytes[16..24], &1.5f64.to_le_bytes());
    assert_eq!(Sample::from_bytes(Topic::Pose, &bytes), Some(sample));
    assert_eq!(Sample::from_bytes(Topic::Pose, &bytes[..39]), None);
    assert!(matches!(
        Sample::from_bytes(Topic::MeasuredPose, &bytes),
        Some(Sample::MeasuredPose(_))
    ));
}

#[test]
fn the_five_services_keep_their_heartbeat_numbers() {
    // Fixed on the wire: drivers in other languages send them (docs/interfaces.md); the
    // estimator, added later between the disturbance and the controller, takes the next.
    let numbers = [
        ("reference", 0),
        ("plant", 1),
        ("disturbance", 2),
        ("controller", 3),
        ("logger", 4),
        ("estimator", 5),
    ];
    for (name, number) in numbers {
        let service = Service::from_name(name).unwrap();
        assert_eq!(service.wire_number(), number, "{name}");
        assert_eq!(Service::from_wire_number(number), Some(service), "{name}");
    }
    assert_eq!(Service::from_wire_number(u32::MAX), None);
    let listed: Vec<String> = numbers.iter().map(|(n, i)| format!("{i} {n}")).collect();
    let workspace = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let interfaces = std::fs::read_to_string(workspace.join("docs/interfaces.md")).unwrap();
    let interfaces = interfaces.split_whitespace().collect::<Vec<_>>().join(" ");
    assert!(
        interfaces.contains(&format!("u32 service ({}", listed.join(", "))),
        "docs/interfaces.md does not list the heartbeat numbers {listed:?}"
    );
    let driver =
        std::fs::read_to_string(workspace.join("examples/python/it2track_plant.py")).unwrap();
    assert!(driver.contains("PLANT_SERVICE_INDEX = 1 "));
}

/// The topic table docs/interfaces.md must hold, made from the graph.
fn topic_table() -> String {
    let mut table = String::from(
        "| topic | type name | size | published by | subscribed by (* wakes it, ~ may be waited for) |\n\
         |---|---|---|---|---|\n",
    );
    for topic in Topic::ALL {
        let by: Vec<&str> = publishers(topic).map(|w| w.name).collect();
        let to: Vec<String> = participants()
            .filter_map(|w| {
                let input = w.input(topic)?;
                let mark = match input.wakes {
                    Wakes::Always => "*",
                    Wakes::Never => "",
                    Wakes::WhenAwaited => "~",
                };
                Some(format!("{}{mark}", w.name))
            })
            .collect();
        table += &format!(
            "| `{}` | `{}` | {} | {} | {} |\n",
            topic.name(),
            topic.payload_type_name(),
            topic.payload_size(),
            by.join(", "),
            to.join(", ")
        );
    }
    table
}

#[test]
fn the_interface_document_lists_the_graphs_topics() {
    let doc = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../docs/interfaces.md"
    ))
    .unwrap();
    let table = topic_table();
    assert!(
        doc.contains(&table),
        "docs/interfaces.md must hold this topic table, as the graph has it:\n{table}"
    );
}

#[test]
fn the_services_crate_builds_without_iceoryx2() {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let tree = std::process::Command::new(cargo)
        .args([
            "tree",
            "-p",
            "it2track-services",
            "-e",
            "normal",
            "--prefix",
            "none",
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert!(
        tree.status.success(),
        "{}",
        String::from_utf8_lossy(&tree.stderr)
    );
    let tree = String::from_utf8(tree.stdout).unwrap();
    assert!(tree.contains("it2track-types"), "{tree}");
    for transport in ["iceoryx2 ", "ctrlc "] {
        assert!(
            !tree.lines().any(|l| l.starts_with(transport)),
            "it2track-services depends on {transport}:\n{tree}"
        );
    }
}

/// The modules a source file names in its `use`, `crate::` and `super::` paths.
fn imports(file: &Path, root: &Path) -> BTreeSet<PathBuf> {
    // Comments name modules without depending on them.
    let text: String = std::fs::read_to_string(file)
        .unwrap()
        .lines()
        .filter(|l| !l.trim_start().starts_with("//"))
        .collect::<Vec<_>>()
        .join("\n");
    let module = module_of(file, root);
    let mut found = BTreeSet::new();
    for (prefix, base) in [("crate::", Vec::new()), ("super::", parent(&module))] {
        for part in text.split(prefix).skip(1) {
            let path: Vec<String> = part
                .split(|c: char| !(c.is_alphanumeric() || c == '_' || c == ':'))
                .next()
                .unwrap_or("")
                .split("::")
                .filter(|s| !s.is_empty())
                .map(str::to_string)
                .collect();
            let mut segments = base.clone();
            segments.extend(path);
            // The longest prefix that is a module file.
            while !segments.is_empty() {
                if let Some(f) = module_file(root, &segments) {
                    if f != file {
                        found.insert(f);
                    }
                    break;
                }
                segments.pop();
            }
        }
    }
    found
}

fn module_of(file: &Path, root: &Path) -> Vec<String> {
    let relative = file.strip_prefix(root).unwrap().with_extension("");
    let mut segments: Vec<String> = relative
        .iter()
        .map(|s| s.to_string_lossy().to_string())
        .collect();
    if matches!(
        segments.last().map(String::as_str),
        Some("mod" | "lib" | "main")
    ) {
        segments.pop();
    }
    segments
}

fn parent(module: &[String]) -> Vec<String> {
    module[..module.len().saturating_sub(1)].to_vec()
}

fn module_file(root: &Path, segments: &[String]) -> Option<PathBuf> {
    let joined: PathBuf = segments.iter().collect();
    [
        root.join(&joined).with_extension("rs"),
        root.join(&joined).join("mod.rs"),
    ]
    .into_iter()
    .find(|p| p.is_file())
}

fn sources(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap().flatten() {
        let path = entry.path();
        if path.is_dir() {
            sources(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

#[test]
fn no_module_imports_another_that_imports_it_back() {
    let workspace = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    for krate in [
        "shared-types",
        "services",
        "transports/iceoryx2",
        "orchestrator",
    ] {
        let root = workspace.join(krate).join("src");
        let mut files = Vec::new();
        sources(&root, &mut files);
        let edges: BTreeMap<PathBuf, BTreeSet<PathBuf>> = files
            .iter()
            .map(|f| (f.clone(), imports(f, &root)))
            .collect();
        // Depth-first search for a cycle.
        fn visit(
            node: &PathBuf,
            edges: &BTreeMap<PathBuf, BTreeSet<PathBuf>>,
            stack: &mut Vec<PathBuf>,
            done: &mut BTreeSet<PathBuf>,
        ) -> Option<Vec<PathBuf>> {
            if let Some(at) = stack.iter().position(|n| n == node) {
                return Some(stack[at..].to_vec());
            }
            if !done.insert(node.clone()) {
                return None;
            }
            stack.push(node.clone());
            for next in edges.get(node).into_iter().flatten() {
                if let Some(cycle) = visit(next, edges, stack, done) {
                    return Some(cycle);
                }
            }
            stack.pop();
            None
        }
        let mut done = BTreeSet::new();
        for file in &files {
            if let Some(cycle) = visit(file, &edges, &mut Vec::new(), &mut done) {
                panic!("{krate}: modules import each other in a circle: {cycle:?}");
            }
        }
    }
}
