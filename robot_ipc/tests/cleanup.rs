//! The end of a prefix: after its last node, nothing of it stays in the iceoryx2 folder or in
//! /dev/shm once `release_domain` ran; while a node or service lives, it keeps everything.

use robot_ipc::cleanup::{files_of_prefix, release_domain};
use robot_ipc::{create_node, IpcSettings, Qos, Receiver, Sender};
use shared_types::messages::{ProcessKind, Status};

fn config(test: &str) -> iceoryx2::config::Config {
    IpcSettings {
        prefix: format!("rc_{}_{test}", std::process::id()),
        config_file: None,
    }
    .config()
    .unwrap()
}

#[test]
fn the_node_counter_segment_is_left_by_iceoryx2_and_removed_by_release_domain() {
    let cfg = config("release");
    {
        let node = create_node(&cfg, ProcessKind::Estimator).unwrap();
        let _rx = Receiver::<Status>::new(&node, "t/status", Qos::STATUS).unwrap();
        let _tx =
            Sender::<Status>::new(&node, "t/status", Qos::STATUS, ProcessKind::SensorSim).unwrap();
        assert!(
            files_of_prefix(&cfg).len() > 5,
            "{:?}",
            files_of_prefix(&cfg)
        );
        // in use: kept
        let r = release_domain(&cfg).unwrap();
        assert_eq!((r.nodes_left, r.segment_removed), (1, false));
        assert_eq!(r.services_left, ["t/status"]);
    }
    // every port and node dropped: iceoryx2 0.10 removes all but the node-counter segment
    let left = files_of_prefix(&cfg);
    assert_eq!(left.len(), 1, "{left:?}");
    assert!(
        left[0].starts_with("/dev/shm") && left[0].to_string_lossy().ends_with(".global_mgmt"),
        "{left:?}"
    );
    let r = release_domain(&cfg).unwrap();
    assert_eq!((r.nodes_left, r.segment_removed), (0, true));
    assert_eq!(files_of_prefix(&cfg), Vec::<std::path::PathBuf>::new());
    // a second release finds nothing to do
    assert!(!release_domain(&cfg).unwrap().segment_removed);
}
