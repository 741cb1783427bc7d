//! Open Interface commands: encoding for the driver, and an incremental decoder for the
//! emulator. One table of data lengths serves both, so a command is never sent short (a short
//! command makes the OI swallow the next opcodes as data).

/// Longest encoded command we produce or accept (a Stream or Query List of 64 ids).
pub const MAX_COMMAND_LEN: usize = 2 + MAX_IDS;
/// Most packet ids one Stream or Query List may name.
pub const MAX_IDS: usize = 64;
/// Wheel speed limit, mm/s.
pub const MAX_SPEED_MM_S: i16 = 500;

/// An encoded command, ready to write.
pub type Encoded = heapless::Vec<u8, MAX_COMMAND_LEN>;

/// Every command of the Open Interface table in docs/create2.md ("Commands").
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Command {
    /// 128: to Passive.
    Start,
    /// 7: to Off; the robot prints a banner.
    Reset,
    /// 173: to Off, stream stops.
    Stop,
    /// 129: baud code (11 = 115200, 7 = 19200).
    Baud(u8),
    /// 131.
    Safe,
    /// 132.
    Full,
    /// 133: to Passive.
    Power,
    /// 137: velocity mm/s, radius mm (0x8000 / 0x7FFF straight, -1 CW, 1 CCW).
    Drive { velocity: i16, radius: i16 },
    /// 145: wheel speeds mm/s, right first on the wire.
    DriveDirect { right: i16, left: i16 },
    /// 146: wheel PWM -255..255, right first.
    DrivePwm { right: i16, left: i16 },
    /// 139.
    Leds { bits: u8, colour: u8, intensity: u8 },
    /// 140: song 0-4, 1-16 notes of (MIDI note, duration in 1/64 s).
    Song {
        number: u8,
        notes: heapless::Vec<(u8, u8), 16>,
    },
    /// 141.
    Play(u8),
    /// 142: one packet (single or group), answered with its raw data.
    Sensors(u8),
    /// 149: packets answered back to back, no framing.
    QueryList(heapless::Vec<u8, MAX_IDS>),
    /// 148: packets streamed in checksummed frames every 15 ms.
    Stream(heapless::Vec<u8, MAX_IDS>),
    /// 150: false pauses, true resumes.
    PauseStream(bool),
}

/// A command that cannot be put on the wire as asked.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum CommandError {
    #[error("wheel speed {0} mm/s is outside -500..=500")]
    Speed(i16),
    #[error("PWM {0} is outside -255..=255")]
    Pwm(i16),
    #[error("song {number} with {notes} notes: songs are 0-4 with 1-16 notes")]
    Song { number: u8, notes: usize },
    #[error("packet id {0} is not a sensor packet or group")]
    PacketId(u8),
    #[error("a stream or query list needs 1-{MAX_IDS} packet ids, got {0}")]
    IdCount(usize),
}

pub mod op {
    pub const START: u8 = 128;
    pub const RESET: u8 = 7;
    pub const STOP: u8 = 173;
    pub const BAUD: u8 = 129;
    pub const SAFE: u8 = 131;
    pub const FULL: u8 = 132;
    pub const POWER: u8 = 133;
    pub const DRIVE: u8 = 137;
    pub const DRIVE_DIRECT: u8 = 145;
    pub const DRIVE_PWM: u8 = 146;
    pub const LEDS: u8 = 139;
    pub const SONG: u8 = 140;
    pub const PLAY: u8 = 141;
    pub const SENSORS: u8 = 142;
    pub const QUERY_LIST: u8 = 149;
    pub const STREAM: u8 = 148;
    pub const PAUSE_STREAM: u8 = 150;
}

/// Data bytes that follow `opcode`, given the data bytes seen so far (`first` is the first
/// data byte when there is one). None: not an opcode. For variable-length commands the answer
/// before the first data byte is 1 (read the count first).
pub fn data_len(opcode: u8, first: Option<u8>) -> Option<usize> {
    Some(match opcode {
        op::START | op::RESET | op::STOP | op::SAFE | op::FULL | op::POWER => 0,
        op::BAUD | op::PLAY | op::SENSORS | op::PAUSE_STREAM => 1,
        op::DRIVE | op::DRIVE_DIRECT | op::DRIVE_PWM => 4,
        op::LEDS => 3,
        // Song: number, length, then 2 bytes a note.
        op::SONG => match first {
            None => 1,
            Some(_) => 2,
        },
        op::QUERY_LIST | op::STREAM => match first {
            None => 1,
            Some(n) => 1 + n as usize,
        },
        _ => return None,
    })
}

fn check_ids(ids: &[u8]) -> Result<(), CommandError> {
    if ids.is_empty() || ids.len() > MAX_IDS {
        return Err(CommandError::IdCount(ids.len()));
    }
    match ids
        .iter()
        .find(|&&id| super::packet::data_len(id).is_none())
    {
        Some(&id) => Err(CommandError::PacketId(id)),
        None => Ok(()),
    }
}

impl Command {
    /// Drive Direct with both speeds checked against the 500 mm/s limit.
    pub fn drive_direct(left: i16, right: i16) -> Result<Command, CommandError> {
        for s in [left, right] {
            if !(-MAX_SPEED_MM_S..=MAX_SPEED_MM_S).contains(&s) {
                return Err(CommandError::Speed(s));
            }
        }
        Ok(Command::DriveDirect { right, left })
    }

    /// Stream of `ids`, checked (known ids, 1-64 of them).
    pub fn stream(ids: &[u8]) -> Result<Command, CommandError> {
        check_ids(ids)?;
        Ok(Command::Stream(
            heapless::Vec::from_slice(ids).map_err(|_| CommandError::IdCount(ids.len()))?,
        ))
    }

    /// Query List of `ids`, checked.
    pub fn query_list(ids: &[u8]) -> Result<Command, CommandError> {
        check_ids(ids)?;
        Ok(Command::QueryList(
            heapless::Vec::from_slice(ids).map_err(|_| CommandError::IdCount(ids.len()))?,
        ))
    }

    /// Checks ranges the wire cannot express safely.
    pub fn validate(&self) -> Result<(), CommandError> {
        match self {
            Command::DriveDirect { right, left } => {
                Command::drive_direct(*left, *right).map(|_| ())
            }
            Command::Drive { velocity, .. } if velocity.abs() > MAX_SPEED_MM_S => {
                Err(CommandError::Speed(*velocity))
            }
            Command::DrivePwm { right, left } => match [right, left]
                .into_iter()
                .find(|p| !(-255..=255).contains(*p))
            {
                Some(p) => Err(CommandError::Pwm(*p)),
                None => Ok(()),
            },
            Command::Song { number, notes } if *number > 4 || notes.is_empty() => {
                Err(CommandError::Song {
                    number: *number,
                    notes: notes.len(),
                })
            }
            Command::Sensors(id) if super::packet::data_len(*id).is_none() => {
                Err(CommandError::PacketId(*id))
            }
            Command::QueryList(ids) | Command::Stream(ids) => check_ids(ids),
            _ => Ok(()),
        }
    }

    /// The bytes to write, after [`Command::validate`].
    pub fn encode(&self) -> Result<Encoded, CommandError> {
        self.validate()?;
        let mut out = Encoded::new();
        let mut put = |bytes: &[u8]| {
            // Every command fits MAX_COMMAND_LEN once validated.
            let _ = out.extend_from_slice(bytes);
        };
        let be = |v: i16| v.to_be_bytes();
        match self {
            Command::Start => put(&[op::START]),
            Command::Reset => put(&[op::RESET]),
            Command::Stop => put(&[op::STOP]),
            Command::Baud(code) => put(&[op::BAUD, *code]),
            Command::Safe => put(&[op::SAFE]),
            Command::Full => put(&[op::FULL]),
            Command::Power => put(&[op::POWER]),
            Command::Drive { velocity, radius } => {
                put(&[op::DRIVE]);
                put(&be(*velocity));
                put(&be(*radius));
            }
            Command::DriveDirect { right, left } => {
                put(&[op::DRIVE_DIRECT]);
                put(&be(*right));
                put(&be(*left));
            }
            Command::DrivePwm { right, left } => {
                put(&[op::DRIVE_PWM]);
                put(&be(*right));
                put(&be(*left));
            }
            Command::Leds {
                bits,
                colour,
                intensity,
            } => put(&[op::LEDS, *bits, *colour, *intensity]),
            Command::Song { number, notes } => {
                put(&[op::SONG, *number, notes.len() as u8]);
                for (note, duration) in notes {
                    put(&[*note, *duration]);
                }
            }
            Command::Play(song) => put(&[op::PLAY, *song]),
            Command::Sensors(id) => put(&[op::SENSORS, *id]),
            Command::QueryList(ids) => {
                put(&[op::QUERY_LIST, ids.len() as u8]);
                put(ids);
            }
            Command::Stream(ids) => {
                put(&[op::STREAM, ids.len() as u8]);
                put(ids);
            }
            Command::PauseStream(resume) => put(&[op::PAUSE_STREAM, u8::from(*resume)]),
        }
        Ok(out)
    }
}

/// What the decoder made of one byte.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Decoded {
    /// More bytes needed.
    Pending,
    /// A whole command.
    Command(Command),
    /// A byte that is not an opcode, outside any command (the OI ignores it).
    Ignored(u8),
    /// A whole command whose data is out of range (e.g. a song of 20 notes); the OI ignores it.
    Invalid(CommandError),
}

/// Reassembles commands byte by byte, as the OI does: once an opcode is seen, the next bytes
/// are its data, whatever they are.
#[derive(Clone, Debug, Default)]
pub struct CommandDecoder {
    opcode: Option<u8>,
    data: heapless::Vec<u8, { 2 + 2 * 16 + MAX_IDS }>,
    /// For Stream / Query List with more than MAX_IDS ids: bytes still to swallow.
    skip: usize,
}

impl CommandDecoder {
    pub fn new() -> CommandDecoder {
        CommandDecoder::default()
    }

    /// True while a command is half received.
    pub fn is_pending(&self) -> bool {
        self.opcode.is_some()
    }

    pub fn push(&mut self, byte: u8) -> Decoded {
        let Some(opcode) = self.opcode else {
            return match data_len(byte, None) {
                None => Decoded::Ignored(byte),
                Some(0) => Decoded::Command(finish(byte, &[])),
                Some(_) => {
                    self.opcode = Some(byte);
                    self.data.clear();
                    Decoded::Pending
                }
            };
        };
        if self.skip > 0 {
            self.skip -= 1;
            if self.skip == 0 {
                self.opcode = None;
                return Decoded::Invalid(CommandError::IdCount(self.data[0] as usize));
            }
            return Decoded::Pending;
        }
        let _ = self.data.push(byte);
        let first = self.data.first().copied();
        let need = match (opcode, first) {
            (op::SONG, Some(_)) if self.data.len() >= 2 => 2 + 2 * self.data[1] as usize,
            _ => data_len(opcode, first).unwrap_or(0),
        };
        if (opcode == op::STREAM || opcode == op::QUERY_LIST) && self.data.len() == 1 {
            let n = byte as usize;
            if n > MAX_IDS {
                self.skip = n;
                return Decoded::Pending;
            }
            if n == 0 {
                self.opcode = None;
                return Decoded::Invalid(CommandError::IdCount(0));
            }
        }
        if opcode == op::SONG && self.data.len() == 2 && !(1..=16).contains(&self.data[1]) {
            // The OI still reads the notes it was told about; we cannot hold more than 16,
            // so refuse here and let the rest fall through as (ignored) bytes.
            self.opcode = None;
            return Decoded::Invalid(CommandError::Song {
                number: self.data[0],
                notes: self.data[1] as usize,
            });
        }
        if self.data.len() < need {
            return Decoded::Pending;
        }
        self.opcode = None;
        let cmd = finish(opcode, &self.data);
        match cmd.validate() {
            Ok(()) => Decoded::Command(cmd),
            Err(e) => Decoded::Invalid(e),
        }
    }
}

fn finish(opcode: u8, d: &[u8]) -> Command {
    let i16_at = |k: usize| i16::from_be_bytes([d[k], d[k + 1]]);
    match opcode {
        op::START => Command::Start,
        op::RESET => Command::Reset,
        op::STOP => Command::Stop,
        op::SAFE => Command::Safe,
        op::FULL => Command::Full,
        op::POWER => Command::Power,
        op::BAUD => Command::Baud(d[0]),
        op::PLAY => Command::Play(d[0]),
        op::SENSORS => Command::Sensors(d[0]),
        op::PAUSE_STREAM => Command::PauseStream(d[0] != 0),
        op::DRIVE => Command::Drive {
            velocity: i16_at(0),
            radius: i16_at(2),
        },
        op::DRIVE_DIRECT => Command::DriveDirect {
            right: i16_at(0),
            left: i16_at(2),
        },
        op::DRIVE_PWM => Command::DrivePwm {
            right: i16_at(0),
            left: i16_at(2),
        },
        op::LEDS => Command::Leds {
            bits: d[0],
            colour: d[1],
            intensity: d[2],
        },
        op::SONG => Command::Song {
            number: d[0],
            notes: d[2..].chunks_exact(2).map(|c| (c[0], c[1])).collect(),
        },
        op::QUERY_LIST => Command::QueryList(d[1..].iter().copied().collect()),
        op::STREAM => Command::Stream(d[1..].iter().copied().collect()),
        // data_len() only admits the opcodes above.
        _ => Command::Start,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn round_trip(cmd: Command) {
        let bytes = cmd.encode().unwrap();
        let mut dec = CommandDecoder::new();
        let mut got = None;
        for (k, &b) in bytes.iter().enumerate() {
            match dec.push(b) {
                Decoded::Pending => assert!(k + 1 < bytes.len(), "{cmd:?} ended early"),
                Decoded::Command(c) => {
                    assert_eq!(k + 1, bytes.len());
                    got = Some(c)
                }
                other => panic!("{cmd:?}: {other:?}"),
            }
        }
        assert_eq!(got, Some(cmd));
    }

    #[test]
    fn every_command_round_trips() {
        for cmd in [
            Command::Start,
            Command::Reset,
            Command::Stop,
            Command::Baud(11),
            Command::Safe,
            Command::Full,
            Command::Power,
            Command::Drive {
                velocity: -200,
                radius: i16::MIN,
            },
            Command::drive_direct(-500, 500).unwrap(),
            Command::DrivePwm {
                right: -255,
                left: 10,
            },
            Command::Leds {
                bits: 2,
                colour: 128,
                intensity: 255,
            },
            Command::Song {
                number: 3,
                notes: [(60, 16), (62, 8)].into_iter().collect(),
            },
            Command::Play(3),
            Command::Sensors(100),
            Command::query_list(&[7, 43, 44]).unwrap(),
            Command::stream(&[7, 9, 10, 11, 12, 35, 43, 44]).unwrap(),
            Command::PauseStream(true),
        ] {
            round_trip(cmd);
        }
    }

    #[test]
    fn drive_direct_is_right_then_left_big_endian() {
        let b = Command::drive_direct(-1, 300).unwrap().encode().unwrap();
        assert_eq!(&b[..], &[145, 0x01, 0x2C, 0xFF, 0xFF]);
    }

    #[test]
    fn out_of_range_commands_are_refused() {
        assert_eq!(Command::drive_direct(501, 0), Err(CommandError::Speed(501)));
        assert_eq!(Command::stream(&[7, 99]), Err(CommandError::PacketId(99)));
        assert_eq!(Command::stream(&[]), Err(CommandError::IdCount(0)));
    }

    #[test]
    fn a_short_command_swallows_the_next_opcode_as_data() {
        // 145 with three data bytes, then Safe (131): the OI takes 131 as the last data byte.
        let mut dec = CommandDecoder::new();
        for b in [145, 0, 100, 0] {
            assert_eq!(dec.push(b), Decoded::Pending);
        }
        assert_eq!(
            dec.push(131),
            Decoded::Command(Command::DriveDirect {
                right: 100,
                left: 131
            })
        );
    }

    #[test]
    fn non_opcodes_are_ignored() {
        let mut dec = CommandDecoder::new();
        assert_eq!(dec.push(19), Decoded::Ignored(19));
        assert_eq!(dec.push(b'a'), Decoded::Ignored(b'a'));
    }
}
