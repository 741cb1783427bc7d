//! The byte link to the robot, behind two small traits so the driver is generic over it: a
//! serial port on the robot, the emulator's pseudo-terminal offline, a scripted double in
//! tests. A [`Connector`] can open the link again after a hang-up.

use crate::input::FileKind;
use std::io::{self, Read, Write};
use std::time::Duration;

/// A bidirectional byte link with a read timeout.
pub trait Link: Read + Write + Send {
    /// How long a `read` may block before it returns `TimedOut` (or `WouldBlock`).
    fn set_read_timeout(&mut self, timeout: Duration) -> io::Result<()>;
    /// Throws away bytes received but not yet read.
    fn clear_input(&mut self) -> io::Result<()>;
}

/// Opens a [`Link`], as often as needed.
pub trait Connector {
    type Link: Link;
    fn connect(&mut self) -> io::Result<Self::Link>;
    /// The port's name, for messages.
    fn name(&self) -> String;
}

impl Link for Box<dyn serialport::SerialPort> {
    fn set_read_timeout(&mut self, timeout: Duration) -> io::Result<()> {
        self.set_timeout(timeout).map_err(io::Error::from)
    }
    fn clear_input(&mut self) -> io::Result<()> {
        self.clear(serialport::ClearBuffer::Input)
            .map_err(io::Error::from)
    }
}

/// A serial port by path, 8N1 without flow control (docs/create2.md, "Link").
#[derive(Clone, Debug)]
pub struct SerialConnector {
    pub port: String,
    pub baud: u32,
}

impl SerialConnector {
    pub fn new(port: impl Into<String>, baud: u32) -> SerialConnector {
        SerialConnector {
            port: port.into(),
            baud,
        }
    }
}

impl Connector for SerialConnector {
    type Link = Box<dyn serialport::SerialPort>;

    fn connect(&mut self) -> io::Result<Self::Link> {
        // A file, folder or FIFO named as the port is no serial line: say so before open().
        if let Ok(meta) = std::fs::metadata(&self.port) {
            let what = FileKind::of(meta.file_type());
            if what != FileKind::CharDevice {
                return Err(io::Error::new(
                    io::ErrorKind::InvalidInput,
                    format!("not a serial port ({what})"),
                ));
            }
        }
        // serialport puts the line in raw mode before we write: on a pty, 0x13 (the stream
        // header) would otherwise be XOFF and 0x03 an interrupt.
        serialport::new(&self.port, self.baud)
            .data_bits(serialport::DataBits::Eight)
            .parity(serialport::Parity::None)
            .stop_bits(serialport::StopBits::One)
            .flow_control(serialport::FlowControl::None)
            .timeout(Duration::from_millis(20))
            .open()
            .map_err(io::Error::from)
            .map_err(|e| {
                // ENOTTY (serialport keeps only its text, "Not a typewriter") from a
                // character device that is no terminal, such as /dev/null.
                if e.to_string().contains("Not a typewriter") {
                    io::Error::new(e.kind(), "not a serial port or terminal")
                } else {
                    e
                }
            })
    }

    fn name(&self) -> String {
        self.port.clone()
    }
}
