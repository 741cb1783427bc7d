//! What a base reports beside its moves: what its driver handled on its own (a stall, a
//! reconnect, a drop to Passive) and the battery. A robot's driver reports both through
//! [`Base::telemetry`](crate::hal::Base::telemetry); the control loop reads it from its base
//! before and after every step, logs what changed in the step, shows it in the progress line
//! and stops on a low battery. The simulator reports nothing, so its run logs keep their
//! bytes.

use serde::ser::SerializeSeq;
use serde::{Deserialize, Serialize, Serializer};

/// Something a base's driver did on its own during a step.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BaseEvent {
    /// No valid sensor frame within the frame timeout: the wheels were stopped.
    Stall,
    /// After a stall, frames came back on the same link (no reconnect needed).
    StallRecovered,
    /// The link was reopened and the handshake redone.
    Reconnect,
    /// The robot had dropped to Passive and was sent Safe again.
    SafeReentry,
    /// An encoder sample was dropped as a glitch (a damaged frame that passed its checksum).
    OdometryGlitch,
}

impl BaseEvent {
    pub const COUNT: usize = 5;
    /// Every event, in the order [`EventCounts`] keeps them.
    pub const ALL: [BaseEvent; BaseEvent::COUNT] = [
        BaseEvent::Stall,
        BaseEvent::StallRecovered,
        BaseEvent::Reconnect,
        BaseEvent::SafeReentry,
        BaseEvent::OdometryGlitch,
    ];

    /// The name the run log and the summary use.
    pub fn name(self) -> &'static str {
        match self {
            BaseEvent::Stall => "stall",
            BaseEvent::StallRecovered => "stall_recovered",
            BaseEvent::Reconnect => "reconnect",
            BaseEvent::SafeReentry => "safe_reentry",
            BaseEvent::OdometryGlitch => "odometry_glitch",
        }
    }

    fn index(self) -> usize {
        self as usize
    }
}

impl std::fmt::Display for BaseEvent {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// How many times each [`BaseEvent`] happened. Fixed-size, so a step's counts cost no
/// allocation; serialized as the run log's `events` list, one name per occurrence.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct EventCounts([u64; BaseEvent::COUNT]);

impl EventCounts {
    pub fn get(&self, event: BaseEvent) -> u64 {
        self.0[event.index()]
    }

    pub fn set(&mut self, event: BaseEvent, n: u64) {
        self.0[event.index()] = n;
    }

    pub fn add(&mut self, other: &EventCounts) {
        for (a, b) in self.0.iter_mut().zip(other.0) {
            *a = a.saturating_add(b);
        }
    }

    /// True where nothing happened.
    pub fn is_empty(&self) -> bool {
        self.0.iter().all(|&n| n == 0)
    }

    /// What happened after `earlier` (counts that went down, a driver replaced, count 0).
    pub fn since(&self, earlier: &EventCounts) -> EventCounts {
        let mut d = EventCounts::default();
        for (k, out) in d.0.iter_mut().enumerate() {
            *out = self.0[k].saturating_sub(earlier.0[k]);
        }
        d
    }

    /// Each event with its count, the ones that did not happen included.
    pub fn iter(&self) -> impl Iterator<Item = (BaseEvent, u64)> + '_ {
        BaseEvent::ALL.iter().map(|&e| (e, self.get(e)))
    }

    /// From a list of events, one per occurrence (the run log's form).
    pub fn from_events(events: &[BaseEvent]) -> EventCounts {
        let mut c = EventCounts::default();
        for &e in events {
            c.0[e.index()] = c.0[e.index()].saturating_add(1);
        }
        c
    }
}

impl Serialize for EventCounts {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let total = self.0.iter().fold(0u64, |t, &n| t.saturating_add(n));
        let mut seq = s.serialize_seq(usize::try_from(total).ok())?;
        for (event, n) in self.iter() {
            for _ in 0..n {
                seq.serialize_element(&event)?;
            }
        }
        seq.end()
    }
}

/// The battery as the robot reports it (Create 2: packets 25, 26 and 22).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Battery {
    pub charge_mah: u16,
    pub capacity_mah: u16,
    /// Charge over capacity, 0-100, to 0.1; absent where the capacity reads 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub percent: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub voltage_mv: Option<u16>,
}

impl Battery {
    pub fn new(charge_mah: u16, capacity_mah: u16, voltage_mv: Option<u16>) -> Battery {
        let percent = (capacity_mah > 0).then(|| {
            let p = (f64::from(charge_mah) / f64::from(capacity_mah) * 100.0).min(100.0);
            (p * 10.0).round() / 10.0
        });
        Battery {
            charge_mah,
            capacity_mah,
            percent,
            voltage_mv,
        }
    }
}

/// What a base has reported so far: its events since it connected, and its newest battery
/// reading (see [`Base::telemetry`](crate::hal::Base::telemetry)). Fixed-size and `Copy`:
/// reading it every step costs no allocation.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Telemetry {
    pub events: EventCounts,
    pub battery: Option<Battery>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_serialize_as_one_name_per_occurrence_and_read_back() {
        let mut c = EventCounts::default();
        assert!(c.is_empty());
        c.set(BaseEvent::Stall, 2);
        c.set(BaseEvent::Reconnect, 1);
        let text = serde_json::to_string(&c).unwrap();
        assert_eq!(text, r#"["stall","stall","reconnect"]"#);
        let back: Vec<BaseEvent> = serde_json::from_str(&text).unwrap();
        assert_eq!(EventCounts::from_events(&back), c);
        let mut later = c;
        later.set(BaseEvent::SafeReentry, 3);
        let d = later.since(&c);
        assert_eq!(d.get(BaseEvent::SafeReentry), 3);
        assert_eq!(d.get(BaseEvent::Stall), 0);
        assert_eq!(c.since(&later).get(BaseEvent::SafeReentry), 0);
    }

    #[test]
    fn battery_percent_is_rounded_and_unknown_without_a_capacity() {
        let b = Battery::new(404, 2696, Some(15_000));
        assert_eq!(b.percent, Some(15.0));
        assert_eq!(Battery::new(3000, 2696, None).percent, Some(100.0));
        let none = Battery::new(10, 0, None);
        assert_eq!(none.percent, None);
        let text = serde_json::to_string(&none).unwrap();
        assert_eq!(text, r#"{"charge_mah":10,"capacity_mah":0}"#);
    }
}
