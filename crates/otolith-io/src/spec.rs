//! The `--source` and `--sink` strings of the command line.

use std::net::{SocketAddr, ToSocketAddrs};
use std::path::PathBuf;

/// How fast a file source is replayed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Pace {
    /// Paced by the file's own timestamps, × this speed.
    Speed(f64),
    /// As fast as possible (sinks then wait for each other: a file has no deadline).
    Max,
}

/// Where samples come from.
#[derive(Debug, Clone, PartialEq)]
pub enum SourceSpec {
    /// `replay:FILE[@SPEED|@max]`: a recording CSV.
    Replay(PathBuf, Pace),
    /// `rift-dump:FILE[@SPEED|@max]`: raw Rift input reports back to back.
    RiftDump(PathBuf, Pace),
    /// `serial:PATH[@BAUD]`: text lines.
    Serial(PathBuf, u32),
    /// `udp:[HOST:]PORT`: datagrams of text lines.
    Udp(SocketAddr),
    /// `freepie:[HOST:]PORT`: FreePIE's Android IMU datagrams.
    FreePie(SocketAddr),
    /// `rift`: the first Rift DK1/DK2 found.
    Rift,
    /// Samples in memory (a BROAD trial read by Python, a simulated session).
    Memory(std::sync::Arc<Vec<otolith::Sample>>, Pace),
}

/// Where outputs go.
#[derive(Debug, Clone, PartialEq)]
pub enum SinkSpec {
    /// `jsonl:PATH` or `jsonl:-` (stdout).
    Jsonl(Option<PathBuf>),
    /// `opentrack:[HOST:]PORT[@RATE]`.
    Opentrack(SocketAddr, f64),
    /// `ws:[HOST:]PORT`.
    Ws(SocketAddr),
}

/// Default baud rate of `serial:`.
pub const DEFAULT_BAUD: u32 = 115_200;
/// Default opentrack rate, Hz (opentrack runs its protocols at 250 Hz).
pub const DEFAULT_OPENTRACK_RATE_HZ: f64 = 250.0;
/// Default opentrack port.
pub const DEFAULT_OPENTRACK_PORT: u16 = 4242;
/// Most WebSocket messages per second.
pub const WS_RATE_HZ: f64 = 60.0;

/// Slowest replay speed: a second of the file per `1 / MIN_REPLAY_SPEED` s of wall time
/// (slower is a typo, and `1e-300` would wait past the end of time between two samples).
pub const MIN_REPLAY_SPEED: f64 = 1e-3;

fn pace(text: Option<&str>) -> Result<Pace, String> {
    match text {
        None => Ok(Pace::Speed(1.0)),
        Some("max") => Ok(Pace::Max),
        Some(s) => match s.parse::<f64>() {
            Ok(v) if v >= MIN_REPLAY_SPEED && v.is_finite() => Ok(Pace::Speed(v)),
            Ok(v) if v > 0.0 && v.is_finite() => Err(format!("speed {s:?} is below the slowest, {MIN_REPLAY_SPEED}")),
            _ => Err(format!("speed {s:?} is not a positive number or max")),
        },
    }
}

/// `[HOST:]PORT` with 127.0.0.1 as the default host.
pub fn address(text: &str, default_port: Option<u16>) -> Result<SocketAddr, String> {
    let text = text.trim();
    let with_host = if text.is_empty() {
        match default_port {
            Some(port) => format!("127.0.0.1:{port}"),
            None => return Err("an address needs a port".into()),
        }
    } else if text.parse::<u16>().is_ok() {
        format!("127.0.0.1:{text}")
    } else {
        text.to_string()
    };
    with_host
        .to_socket_addrs()
        .map_err(|e| format!("{text:?} is not [HOST:]PORT ({e})"))?
        .next()
        .ok_or_else(|| format!("{text:?} resolves to no address"))
}

fn split_at_suffix(text: &str) -> (&str, Option<&str>) {
    match text.rsplit_once('@') {
        Some((head, tail)) => (head, Some(tail)),
        None => (text, None),
    }
}

impl SourceSpec {
    /// Parses a `--source` string.
    pub fn parse(text: &str) -> Result<Self, String> {
        let (kind, rest) = text.split_once(':').unwrap_or((text, ""));
        let error = |e: String| format!("--source {text:?}: {e}");
        match kind {
            "rift" if rest.is_empty() => Ok(Self::Rift),
            "replay" | "rift-dump" => {
                let (path, speed) = split_at_suffix(rest);
                if path.is_empty() {
                    return Err(error("needs a file".into()));
                }
                let pace = pace(speed).map_err(error)?;
                Ok(if kind == "replay" { Self::Replay(path.into(), pace) } else { Self::RiftDump(path.into(), pace) })
            }
            "serial" => {
                let (path, baud) = split_at_suffix(rest);
                let baud = match baud {
                    None => DEFAULT_BAUD,
                    Some(b) => match b.parse::<u32>() {
                        // Baud 0 is termios' "hang up": a port that never reads.
                        Ok(0) => return Err(error(format!("baud {b:?} must be > 0"))),
                        Ok(v) => v,
                        Err(_) => return Err(error(format!("baud {b:?} is not a number"))),
                    },
                };
                if path.is_empty() {
                    return Err(error("needs a device path".into()));
                }
                Ok(Self::Serial(path.into(), baud))
            }
            "udp" => Ok(Self::Udp(address(rest, None).map_err(error)?)),
            "freepie" => Ok(Self::FreePie(address(rest, Some(crate::freepie::DEFAULT_PORT)).map_err(error)?)),
            _ => Err(format!(
                "--source {text:?}: not one of rift, rift-dump:FILE, replay:FILE[@SPEED|@max], serial:PATH[@BAUD], \
                 udp:[HOST:]PORT, freepie:[HOST:]PORT"
            )),
        }
    }

    /// Whether the source has a real-time deadline (then a full queue loses samples
    /// rather than waiting).
    pub fn is_realtime(&self) -> bool {
        !matches!(self, Self::Replay(_, Pace::Max) | Self::RiftDump(_, Pace::Max) | Self::Memory(_, Pace::Max))
    }
}

impl SinkSpec {
    /// Whether the sink writes a file (`jsonl:PATH`).
    pub fn is_file(&self) -> bool {
        matches!(self, Self::Jsonl(Some(_)))
    }

    /// Parses a `--sink` string.
    pub fn parse(text: &str) -> Result<Self, String> {
        let (kind, rest) = text.split_once(':').unwrap_or((text, ""));
        let error = |e: String| format!("--sink {text:?}: {e}");
        match kind {
            "jsonl" if rest == "-" => Ok(Self::Jsonl(None)),
            "jsonl" if !rest.is_empty() => Ok(Self::Jsonl(Some(rest.into()))),
            "opentrack" => {
                let (addr, rate) = split_at_suffix(rest);
                let rate = match rate {
                    None => DEFAULT_OPENTRACK_RATE_HZ,
                    Some(r) => match r.parse::<f64>() {
                        Ok(v) if v > 0.0 && v.is_finite() => v,
                        _ => return Err(error(format!("rate {r:?} is not a positive number of Hz"))),
                    },
                };
                Ok(Self::Opentrack(address(addr, Some(DEFAULT_OPENTRACK_PORT)).map_err(error)?, rate))
            }
            "ws" => Ok(Self::Ws(address(rest, None).map_err(error)?)),
            _ => Err(format!("--sink {text:?}: not one of jsonl:PATH, jsonl:-, opentrack:[HOST:]PORT[@RATE], ws:[HOST:]PORT")),
        }
    }

    /// Short name for messages and the summary.
    pub fn name(&self) -> String {
        match self {
            Self::Jsonl(None) => "jsonl:-".into(),
            Self::Jsonl(Some(p)) => format!("jsonl:{}", p.display()),
            Self::Opentrack(a, rate) => format!("opentrack:{a}@{rate}"),
            Self::Ws(a) => format!("ws:{a}"),
        }
    }

    /// Most outputs per second of sample time, if limited.
    pub fn rate_hz(&self) -> Option<f64> {
        match self {
            Self::Jsonl(_) => None,
            Self::Opentrack(_, rate) => Some(*rate),
            Self::Ws(_) => Some(WS_RATE_HZ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specs_parse_with_defaults() {
        assert_eq!(SourceSpec::parse("replay:a.csv@max").unwrap(), SourceSpec::Replay("a.csv".into(), Pace::Max));
        assert_eq!(SourceSpec::parse("serial:/dev/ttyUSB0").unwrap(), SourceSpec::Serial("/dev/ttyUSB0".into(), 115_200));
        assert_eq!(SourceSpec::parse("freepie:").unwrap(), SourceSpec::FreePie("127.0.0.1:5555".parse().unwrap()));
        assert!(SourceSpec::parse("replay:a.csv@0").is_err() && SourceSpec::parse("tcp:1").is_err());
        assert_eq!(
            SinkSpec::parse("opentrack:").unwrap(),
            SinkSpec::Opentrack("127.0.0.1:4242".parse().unwrap(), 250.0)
        );
        assert_eq!(SinkSpec::parse("jsonl:-").unwrap(), SinkSpec::Jsonl(None));
        assert!(SinkSpec::parse("ws:").is_err());
    }

    #[test]
    fn out_of_range_speeds_and_bauds_are_refused() {
        for text in ["replay:a.csv@1e-300", "replay:a.csv@0.0001", "rift-dump:a.bin@1e-10", "serial:/dev/ttyUSB0@0"] {
            let error = SourceSpec::parse(text).unwrap_err();
            assert!(error.contains(text), "{error}");
        }
        assert_eq!(SourceSpec::parse("replay:a.csv@0.001").unwrap(), SourceSpec::Replay("a.csv".into(), Pace::Speed(0.001)));
    }
}
