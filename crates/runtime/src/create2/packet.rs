//! Sensor packets: the id → (size, signedness) table, the groups, and [`SensorValues`], a
//! fixed array of raw values indexed by packet id with typed accessors.
//!
//! Keeping values raw (as the wire carries them) lets one table drive decoding in the driver
//! and encoding in the emulator, so the two cannot disagree about a packet.

/// The highest single-packet id in the Open Interface.
pub const MAX_PACKET_ID: u8 = 58;

/// Size in bytes and signedness of one single packet (ids 7..=58).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PacketSpec {
    pub id: u8,
    pub size: u8,
    pub signed: bool,
}

/// The single packet with `id`, if it is one (groups are not single packets; see [`group`]).
pub fn packet(id: u8) -> Option<PacketSpec> {
    let (size, signed) = match id {
        7..=18 => (1, false),
        19 | 20 => (2, true),
        21 => (1, false),
        22 => (2, false),
        23 => (2, true),
        24 => (1, true),
        25..=31 => (2, false),
        32 => (1, false),
        33 => (2, false),
        34..=38 => (1, false),
        39..=44 => (2, true),
        45 => (1, false),
        46..=51 => (2, false),
        52 | 53 => (1, false),
        54..=57 => (2, true),
        58 => (1, false),
        _ => return None,
    };
    Some(PacketSpec { id, size, signed })
}

/// The member ids of a group packet, in wire order.
pub fn group(id: u8) -> Option<std::ops::RangeInclusive<u8>> {
    Some(match id {
        0 => 7..=26,
        1 => 7..=16,
        2 => 17..=20,
        3 => 21..=26,
        4 => 27..=34,
        5 => 35..=42,
        6 => 7..=42,
        100 => 7..=58,
        101 => 43..=58,
        106 => 46..=51,
        107 => 54..=58,
        _ => return None,
    })
}

/// The single packets `id` stands for: itself, or a group's members. None if unknown.
pub fn members(id: u8) -> Option<std::ops::RangeInclusive<u8>> {
    match packet(id) {
        Some(_) => Some(id..=id),
        None => group(id),
    }
}

/// Bytes of data `id` (single or group) puts on the wire.
pub fn data_len(id: u8) -> Option<usize> {
    members(id).map(|r| r.map(|m| packet(m).map_or(0, |p| p.size as usize)).sum())
}

/// OI mode as reported by packet 35.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum OiMode {
    Off,
    Passive,
    Safe,
    Full,
}

impl OiMode {
    pub fn from_raw(v: i32) -> Option<OiMode> {
        Some(match v {
            0 => OiMode::Off,
            1 => OiMode::Passive,
            2 => OiMode::Safe,
            3 => OiMode::Full,
            _ => return None,
        })
    }

    pub fn raw(self) -> u8 {
        self as u8
    }
}

/// The mode's name in messages ("Passive"), as the OI spec writes it.
impl std::fmt::Display for OiMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            OiMode::Off => "Off",
            OiMode::Passive => "Passive",
            OiMode::Safe => "Safe",
            OiMode::Full => "Full",
        })
    }
}

/// Raw values of single packets 7..=58 as the wire carries them, plus which ones were set.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SensorValues {
    raw: [i32; MAX_PACKET_ID as usize + 1],
    present: u64,
}

impl Default for SensorValues {
    fn default() -> Self {
        SensorValues {
            raw: [0; MAX_PACKET_ID as usize + 1],
            present: 0,
        }
    }
}

impl SensorValues {
    /// The raw value of single packet `id`, if it was set.
    pub fn get(&self, id: u8) -> Option<i32> {
        (packet(id).is_some() && self.present & (1 << id) != 0).then(|| self.raw[id as usize])
    }

    /// Sets single packet `id`, clamping to what its wire size and sign can carry.
    pub fn set(&mut self, id: u8, value: i32) {
        if let Some(p) = packet(id) {
            let (lo, hi) = match (p.size, p.signed) {
                (1, false) => (0, 255),
                (1, true) => (-128, 127),
                (_, false) => (0, 65535),
                (_, true) => (-32768, 32767),
            };
            self.raw[id as usize] = value.clamp(lo, hi);
            self.present |= 1 << id;
        }
    }

    /// Copies every value present in `other` over this one.
    pub fn merge(&mut self, other: &SensorValues) {
        for id in 7..=MAX_PACKET_ID as usize {
            if other.present & (1 << id) != 0 {
                self.raw[id] = other.raw[id];
            }
        }
        self.present |= other.present;
    }

    /// True if no packet was set.
    pub fn is_empty(&self) -> bool {
        self.present == 0
    }

    /// Decodes the data of packet `id` (single or group) from the front of `data`; returns
    /// the bytes used, or None if `id` is unknown or `data` is too short.
    pub fn decode(&mut self, id: u8, data: &[u8]) -> Option<usize> {
        let need = data_len(id)?;
        if data.len() < need {
            return None;
        }
        let mut at = 0;
        for m in members(id)? {
            let Some(p) = packet(m) else { continue };
            let v = match (p.size, p.signed) {
                (1, false) => data[at] as i32,
                (1, true) => data[at] as i8 as i32,
                (_, false) => u16::from_be_bytes([data[at], data[at + 1]]) as i32,
                (_, true) => i16::from_be_bytes([data[at], data[at + 1]]) as i32,
            };
            self.raw[m as usize] = v;
            self.present |= 1 << m;
            at += p.size as usize;
        }
        Some(at)
    }

    /// Appends the wire data of packet `id` (single or group); unset values go out as 0.
    /// Returns false (and appends nothing) for an unknown id or a full buffer.
    pub fn encode<const N: usize>(&self, id: u8, out: &mut heapless::Vec<u8, N>) -> bool {
        let Some(need) = data_len(id) else {
            return false;
        };
        if out.capacity() - out.len() < need {
            return false;
        }
        for m in members(id).into_iter().flatten() {
            let Some(p) = packet(m) else { continue };
            let v = self.raw[m as usize];
            let bytes = (v as u16).to_be_bytes();
            let slice: &[u8] = if p.size == 1 { &bytes[1..] } else { &bytes };
            // Capacity was checked above.
            let _ = out.extend_from_slice(slice);
        }
        true
    }

    fn flag(&self, id: u8, bit: u8) -> Option<bool> {
        self.get(id).map(|v| v & (1 << bit) != 0)
    }

    pub fn bump_right(&self) -> Option<bool> {
        self.flag(7, 0)
    }
    pub fn bump_left(&self) -> Option<bool> {
        self.flag(7, 1)
    }
    pub fn wheel_drop_right(&self) -> Option<bool> {
        self.flag(7, 2)
    }
    pub fn wheel_drop_left(&self) -> Option<bool> {
        self.flag(7, 3)
    }
    /// Any bumper pressed (packet 7 bits 0-1).
    pub fn bumped(&self) -> Option<bool> {
        self.get(7).map(|v| v & 0b11 != 0)
    }
    /// Any wheel dropped (packet 7 bits 2-3).
    pub fn wheel_dropped(&self) -> Option<bool> {
        self.get(7).map(|v| v & 0b1100 != 0)
    }
    /// Cliff sensors left, front-left, front-right, right (packets 9-12), if all present.
    pub fn cliffs(&self) -> Option<[bool; 4]> {
        Some([
            self.get(9)? != 0,
            self.get(10)? != 0,
            self.get(11)? != 0,
            self.get(12)? != 0,
        ])
    }
    /// Any cliff sensor sees a drop.
    pub fn any_cliff(&self) -> Option<bool> {
        self.cliffs().map(|c| c.iter().any(|&b| b))
    }
    pub fn oi_mode(&self) -> Option<OiMode> {
        self.get(35).and_then(OiMode::from_raw)
    }
    pub fn voltage_mv(&self) -> Option<u16> {
        self.get(22).map(|v| v as u16)
    }
    pub fn current_ma(&self) -> Option<i16> {
        self.get(23).map(|v| v as i16)
    }
    pub fn battery_charge_mah(&self) -> Option<u16> {
        self.get(25).map(|v| v as u16)
    }
    pub fn battery_capacity_mah(&self) -> Option<u16> {
        self.get(26).map(|v| v as u16)
    }
    pub fn left_encoder(&self) -> Option<i16> {
        self.get(43).map(|v| v as i16)
    }
    pub fn right_encoder(&self) -> Option<i16> {
        self.get(44).map(|v| v as i16)
    }
    /// The Clean button held down (packet 18 bit 0). In Safe and Full mode the robot only
    /// reports its buttons; in Passive, Clean starts a cleaning cycle.
    pub fn clean_pressed(&self) -> Option<bool> {
        self.flag(18, 0)
    }
    /// Light bumper bits (packet 45): left, front-left, centre-left, centre-right,
    /// front-right, right.
    pub fn light_bumper(&self) -> Option<u8> {
        self.get(45).map(|v| v as u8)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn group_sizes_match_the_spec() {
        for (g, bytes) in [
            (0, 26),
            (1, 10),
            (2, 6),
            (3, 10),
            (4, 14),
            (5, 12),
            (6, 52),
            (100, 80),
            (101, 28),
            (106, 12),
            (107, 9),
        ] {
            assert_eq!(data_len(g), Some(bytes), "group {g}");
        }
        assert_eq!(data_len(59), None);
        assert_eq!(data_len(8), Some(1));
    }

    #[test]
    fn encode_decode_round_trip_signed_and_unsigned() {
        let mut v = SensorValues::default();
        v.set(43, -2);
        v.set(44, 32767);
        v.set(22, 65535);
        v.set(24, -40);
        v.set(7, 0b0101);
        let mut out: heapless::Vec<u8, 128> = heapless::Vec::new();
        assert!(v.encode(100, &mut out));
        assert_eq!(out.len(), 80);
        let mut back = SensorValues::default();
        assert_eq!(back.decode(100, &out), Some(80));
        for id in [43, 44, 22, 24, 7] {
            assert_eq!(back.get(id), v.get(id), "packet {id}");
        }
        assert_eq!(back.left_encoder(), Some(-2));
        assert_eq!(back.bump_right(), Some(true));
        assert_eq!(back.bump_left(), Some(false));
        assert_eq!(back.wheel_drop_right(), Some(true));
    }

    #[test]
    fn set_clamps_to_the_wire_range() {
        let mut v = SensorValues::default();
        v.set(43, 40000);
        assert_eq!(v.get(43), Some(32767));
        v.set(35, -1);
        assert_eq!(v.get(35), Some(0));
        v.set(3, 1);
        assert_eq!(v.get(3), None, "3 is a group, not a single packet");
    }

    #[test]
    fn decode_refuses_short_data() {
        let mut v = SensorValues::default();
        assert_eq!(v.decode(43, &[1]), None);
        assert!(v.is_empty());
    }
}
