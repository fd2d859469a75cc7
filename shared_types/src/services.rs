//! Service names and quality-of-service sizes of the shared-memory services. Pure data: the
//! iceoryx2 setup that uses it lives in the `robot_ipc` crate.

use crate::messages::Sensor;

/// Attribute key holding [`crate::messages::LAYOUT_VERSION`] on every service.
pub const LAYOUT_ATTRIBUTE: &str = "space_robot.layout_version";

/// Name of a sensor's publish-subscribe service (and of its companion event service).
pub const fn sensor_service(sensor: Sensor) -> &'static str {
    match sensor {
        Sensor::Resolver => "space_robot/sensor/resolver",
        Sensor::Tachometer => "space_robot/sensor/tachometer",
        Sensor::Accelerometer => "space_robot/sensor/accelerometer",
        Sensor::BaseNav => "space_robot/sensor/base_nav",
        Sensor::Actuator => "space_robot/sensor/actuator",
    }
}

pub const ESTIMATES_SERVICE: &str = "space_robot/estimator/estimates";
pub const ESTIMATOR_INFO_SERVICE: &str = "space_robot/estimator/info";
pub const TRUTH_SERVICE: &str = "space_robot/sim/truth";
pub const SIM_STATUS_SERVICE: &str = "space_robot/status/sensor_sim";
pub const ESTIMATOR_STATUS_SERVICE: &str = "space_robot/status/estimator";
pub const MONITOR_STATUS_SERVICE: &str = "space_robot/status/ground_monitor";

/// Ticks the simulator may run ahead of the slowest acknowledging consumer in lockstep mode.
pub const LOCKSTEP_WINDOW: u64 = 64;
/// Subscriber buffer of every sensor service: larger than the lockstep window, so lockstep is
/// lossless without ever blocking a publisher; in realtime it absorbs 1.28 s of stall at 100 Hz.
pub const SENSOR_BUFFER: usize = 128;
/// Entries of the estimator's estimates ring (a reader more than this far behind loses the
/// oldest; the estimator never waits) and subscriber buffer of the truth service.
pub const ESTIMATES_BUFFER: usize = 256;
/// Subscriber buffer of the status services; history 1 so a late subscriber sees the state.
pub const STATUS_BUFFER: usize = 16;
/// Most subscribers on one service (estimator, monitor, sim acks, tools).
pub const MAX_SUBSCRIBERS: usize = 6;
/// Most nodes on one service.
pub const MAX_NODES: usize = 12;

/// Event id a publisher notifies after sending a message.
pub const EVENT_SENT: usize = 1;

/// Event service (no payload) the sensors notify once per tick, after every sensor message of
/// the tick is published: the estimator wakes once per complete tick, not once per message.
pub const TICK_SERVICE: &str = "space_robot/sensor/tick";
/// Event id of [`TICK_SERVICE`]: a tick's sensor messages are all published.
pub const EVENT_TICK_COMPLETE: usize = 2;

/// Every process republishes its status at least this often (ms): its heartbeat, which also
/// hands the status and info history to subscribers that came up late.
pub const HEARTBEAT_MS: u64 = 200;
