//! The live loop end to end over its real transports: files, a pseudo-terminal pair,
//! loopback UDP; sinks read back by the test. Every run is bounded in time.

mod common;

use otolith::{Sample, Tracker};
use otolith_io::output_frame::opentrack_angles_deg;
use otolith_io::rift::{parse_report, RiftDecoder, RiftModel};
use otolith_io::sink::opentrack::decode_datagram;
use otolith_io::{run, Control, LiveConfig, Pace, SinkSpec, SourceSpec};
use serialport::SerialPort;
use std::io::Write;
use std::net::UdpSocket;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Longest any run here may take.
const BOUND: Duration = Duration::from_secs(20);
/// Tolerance of angles decoded from opentrack datagrams, degrees.
const ANGLE_TOLERANCE_DEG: f64 = 1e-9;

fn track_directly(samples: &[Sample]) -> Vec<[f64; 4]> {
    let mut tracker = Tracker::new(otolith::Params::default()).unwrap();
    samples.iter().map(|s| otolith::frames::quat_to_wxyz(&tracker.update(s).world_from_sensor)).collect()
}

fn run_bounded(config: LiveConfig) -> otolith_io::Summary {
    let start = Instant::now();
    let summary = run(&config, Control::new()).unwrap();
    assert!(start.elapsed() < BOUND, "the run took {:?}", start.elapsed());
    summary
}

fn free_udp_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

#[test]
fn rift_dump_replay_is_tracked_end_to_end() {
    let dir = common::temp_dir("rift-dump");
    let session = common::session(4.0, 11);
    let (reports, _) = common::reports(RiftModel::Dk2, &session, |r| 1 + r % 2, 123_456, &[40]);
    let dump = dir.join("capture.bin");
    std::fs::write(&dump, reports.concat()).unwrap();
    let out = dir.join("out.jsonl");
    let summary = run_bounded(LiveConfig::new(
        SourceSpec::RiftDump(dump, Pace::Max),
        vec![SinkSpec::Jsonl(Some(out.clone()))],
    ));
    // The same reports decoded and tracked directly.
    let mut decoder = RiftDecoder::new();
    let (mut samples, mut chunk) = (Vec::new(), Vec::new());
    for r in &reports {
        decoder.decode(&parse_report(r).unwrap(), &mut chunk);
        samples.extend_from_slice(&chunk);
    }
    let expected = track_directly(&samples);
    let lines = common::read_jsonl(&out);
    assert_eq!(lines.len(), samples.len());
    assert_eq!(summary.source.samples, samples.len() as u64);
    assert_eq!(summary.source.lost, decoder.counts.missed_samples);
    assert!(summary.source.lost >= 1);
    for (line, q) in lines.iter().zip(&expected) {
        assert_eq!(common::quaternion(line), *q);
    }
}

#[test]
fn replay_at_max_gives_exactly_the_direct_result() {
    let dir = common::temp_dir("replay");
    let session = common::session(3.0, 5);
    let mut csv = String::from("# simulated\nt_s,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z,mag_x,mag_y,mag_z,temperature_c\n");
    for s in &session {
        let mag = s.mag.map_or(",,".to_string(), |m| format!("{},{},{}", m.x, m.y, m.z));
        csv += &format!("{},{},{},{},{},{},{},{},{}\n", s.t_s, s.gyro.x, s.gyro.y, s.gyro.z, s.accel.x, s.accel.y, s.accel.z, mag, s.temperature_c.unwrap());
    }
    let file = dir.join("session.csv");
    std::fs::write(&file, csv).unwrap();
    let out = dir.join("out.jsonl");
    let summary = run_bounded(LiveConfig::new(SourceSpec::Replay(file, Pace::Max), vec![SinkSpec::Jsonl(Some(out.clone()))]));
    assert_eq!((summary.source.samples, summary.source.malformed, summary.lost()), (session.len() as u64, 0, 0));
    let lines = common::read_jsonl(&out);
    let expected = track_directly(&session);
    assert_eq!(lines.len(), expected.len());
    for (line, q) in lines.iter().zip(&expected) {
        assert_eq!(common::quaternion(line), *q);
    }
}

#[test]
fn serial_lines_through_a_pseudo_terminal_with_garbage() {
    let (mut master, slave) = serialport::TTYPort::pair().unwrap();
    let path = slave.name().unwrap();
    let mut config = LiveConfig::new(SourceSpec::Serial(path.into(), 115_200), vec![]);
    config.duration_s = Some(1.5);
    config.source_options.units = otolith_io::text_line::Units::parse("gyro=dps,accel=g").unwrap();
    let writer = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(200));
        let mut text = b"\xff\xfe garbage\ngyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z\n".to_vec();
        for i in 0..200 {
            text.extend_from_slice(format!("{},0,0,0,0,1\n", i % 7).as_bytes());
            if i == 100 {
                text.extend_from_slice(b"1,2,three\n0,0,0,0,0\n");
            }
        }
        // A partial line split across writes.
        master.write_all(&text[..text.len() - 7]).unwrap();
        master.flush().unwrap();
        std::thread::sleep(Duration::from_millis(100));
        master.write_all(&text[text.len() - 7..]).unwrap();
        master.flush().unwrap();
        std::thread::sleep(Duration::from_millis(1500));
        drop(master);
    });
    let summary = run_bounded(config);
    writer.join().unwrap();
    drop(slave);
    assert_eq!(summary.source.samples, 200);
    // The garbage line (read as a bad header) and the two bad rows.
    assert_eq!(summary.source.malformed, 3);
    assert_eq!(summary.samples_out, 200);
}

#[test]
fn udp_text_and_freepie_over_loopback_with_malformed_datagrams() {
    for freepie in [false, true] {
        let port = free_udp_port();
        let address = format!("127.0.0.1:{port}").parse().unwrap();
        let source = if freepie { SourceSpec::FreePie(address) } else { SourceSpec::Udp(address) };
        let mut config = LiveConfig::new(source, vec![]);
        config.duration_s = Some(1.2);
        let sender = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(200));
            let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
            let send = |bytes: &[u8]| socket.send_to(bytes, ("127.0.0.1", port)).unwrap();
            if freepie {
                for i in 0..100 {
                    send(&otolith_io::freepie::encode_datagram([0.01 * i as f32, 0.0, 0.0], [0.0, 0.0, 9.8], [20.0, 0.0, -40.0], None));
                }
                send(&[1, 1, 0, 0]);
                send(&[0xff; 300]);
            } else {
                send(b"t_s,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z\n");
                for i in 0..50 {
                    // Two lines per datagram, the second without a newline.
                    let t = 0.002 * i as f64;
                    send(format!("{t},0,0,0,0,0,9.8\n{},0,0,0,0,0,9.8", t + 0.001).as_bytes());
                }
                send(b"1,2,3\n");
                send(&[0xc3, 0x28, b'\n']);
            }
        });
        let summary = run_bounded(config);
        sender.join().unwrap();
        assert_eq!(summary.source.samples, 100, "freepie {freepie}");
        assert_eq!(summary.source.malformed, 2, "freepie {freepie}");
        assert_eq!(summary.samples_out, 100);
    }
}

#[test]
fn opentrack_datagrams_are_received_and_decode_to_the_pose() {
    let receiver = UdpSocket::bind("127.0.0.1:0").unwrap();
    receiver.set_read_timeout(Some(Duration::from_millis(500))).unwrap();
    let port = receiver.local_addr().unwrap().port();
    let dir = common::temp_dir("opentrack");
    let out = dir.join("out.jsonl");
    let session = common::session(2.0, 9);
    let config = LiveConfig::new(
        SourceSpec::Memory(Arc::new(session), Pace::Speed(4.0)),
        vec![SinkSpec::Opentrack(format!("127.0.0.1:{port}").parse().unwrap(), 250.0), SinkSpec::Jsonl(Some(out.clone()))],
    );
    // Read as opentrack does, while the run goes on (a socket buffer holds only so many).
    let reading = std::thread::spawn(move || {
        let mut datagrams = Vec::new();
        let mut buffer = [0u8; 128];
        while let Ok(n) = receiver.recv(&mut buffer) {
            assert_eq!(n, 48);
            datagrams.push(decode_datagram(&buffer[..n]).unwrap());
        }
        datagrams
    });
    let summary = run_bounded(config);
    let datagrams = reading.join().unwrap();
    let sink = summary.sinks.iter().find(|s| s.name.starts_with("opentrack")).unwrap();
    assert_eq!(datagrams.len() as u64, sink.written);
    // 250 Hz of sample time over 2 s, less what arrived queued together.
    assert!(sink.written > 100 && sink.written <= 501, "{} datagrams", sink.written);
    // The last datagram is the pose of some sample; every pose's angles are finite and
    // the last one sent matches one of the jsonl poses exactly.
    let last = datagrams.last().unwrap();
    let matches = common::read_jsonl(&out).iter().any(|line| {
        let q = common::quaternion(line);
        let q = otolith::frames::quat_from_wxyz(q).unwrap();
        opentrack_angles_deg(&q).iter().zip(&last[3..]).all(|(a, b)| (a - b).abs() < ANGLE_TOLERANCE_DEG)
    });
    assert!(matches);
    assert_eq!(&last[..3], &[0.0; 3]);
}

#[test]
fn a_quiet_sender_is_reported_and_the_run_ends_on_time() {
    let mut config = LiveConfig::new(SourceSpec::Udp(format!("127.0.0.1:{}", free_udp_port()).parse().unwrap()), vec![]);
    config.duration_s = Some(1.0);
    config.quiet_after_s = 0.3;
    let start = Instant::now();
    let summary = run_bounded(config);
    assert!(start.elapsed() < Duration::from_secs(3));
    assert_eq!((summary.source.samples, summary.quiet_periods), (0, 1));
}

#[test]
fn file_sinks_never_replace_what_they_should_not() {
    let dir = common::temp_dir("file-sinks");
    let session = Arc::new(common::session(0.5, 2));
    let out = dir.join("out.jsonl");
    std::fs::write(&out, "kept\n").unwrap();
    let config = |sinks| LiveConfig::new(SourceSpec::Memory(session.clone(), Pace::Max), sinks);
    // An existing file is refused unless the run may overwrite it, and then replaced.
    let error = run(&config(vec![SinkSpec::Jsonl(Some(out.clone()))]), Control::new()).unwrap_err();
    assert!(error.contains("file exists"), "{error}");
    assert_eq!(std::fs::read_to_string(&out).unwrap(), "kept\n");
    let mut overwriting = config(vec![SinkSpec::Jsonl(Some(out.clone()))]);
    overwriting.overwrite = true;
    run_bounded(overwriting.clone());
    assert_eq!(common::read_jsonl(&out).len(), session.len());
    // Never a device, even when overwriting.
    overwriting.sinks = vec![SinkSpec::Jsonl(Some("/dev/null".into()))];
    let error = run(&overwriting, Control::new()).unwrap_err();
    assert!(error.contains("is a device, not a regular file"), "{error}");
    // A network sink that cannot start leaves no file created, whatever the order given.
    let busy = std::net::TcpListener::bind("127.0.0.1:0").map(|l| (l.local_addr().unwrap(), l)).unwrap();
    let fresh = dir.join("fresh.jsonl");
    let error = run(&config(vec![SinkSpec::Jsonl(Some(fresh.clone())), SinkSpec::Ws(busy.0)]), Control::new()).unwrap_err();
    assert!(!error.is_empty());
    assert!(!fresh.exists(), "{error}");
}

#[test]
fn recentre_makes_the_current_heading_forward() {
    let dir = common::temp_dir("recentre");
    let out = dir.join("out.jsonl");
    let session = common::session(3.0, 4);
    let control = Control::new();
    let config = LiveConfig::new(SourceSpec::Memory(Arc::new(session), Pace::Speed(3.0)), vec![SinkSpec::Jsonl(Some(out.clone()))]);
    let trigger = {
        let control = control.clone();
        std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(500));
            control.request_recentre();
        })
    };
    let summary = run(&config, control).unwrap();
    trigger.join().unwrap();
    assert_eq!(summary.recentres, 1);
    // Just after the recentre the head's forward (+y) points along +y of the output.
    let lines = common::read_jsonl(&out);
    let forward_heading_deg = |line: &serde_json::Value| {
        let q = otolith::frames::quat_from_wxyz(common::quaternion(line)).unwrap();
        let f = q * otolith::Vector3::y();
        (-f.x).atan2(f.y).to_degrees()
    };
    let headings: Vec<f64> = lines.iter().map(forward_heading_deg).collect();
    let jump = headings.windows(2).position(|w| (w[1] - w[0]).abs() > 0.5).expect("a recentre jump");
    assert!(headings[jump + 1].abs() < 0.5, "heading after recentre {}", headings[jump + 1]);
}

#[test]
fn an_unplugged_serial_device_is_reopened_when_it_returns() {
    // The device path is a symlink, as udev's /dev/serial/by-id names are: first to one
    // pseudo-terminal, which goes away, then to a new one.
    let dir = common::temp_dir("unplug");
    let link = dir.join("ttyIMU");
    let (mut first, first_slave) = serialport::TTYPort::pair().unwrap();
    std::os::unix::fs::symlink(first_slave.name().unwrap(), &link).unwrap();
    let mut config = LiveConfig::new(SourceSpec::Serial(link.clone(), 115_200), vec![]);
    config.duration_s = Some(3.0);
    let writer = std::thread::spawn(move || {
        let lines = |from: usize| -> String {
            (from..from + 50).map(|i| format!("{},0,0,0,0,0,9.8\n", 0.001 * i as f64)).collect()
        };
        std::thread::sleep(Duration::from_millis(200));
        first.write_all(format!("t_s,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z\n{}", lines(0)).as_bytes()).unwrap();
        first.flush().unwrap();
        std::thread::sleep(Duration::from_millis(300));
        drop(first);
        drop(first_slave);
        std::thread::sleep(Duration::from_millis(300));
        let (mut second, second_slave) = serialport::TTYPort::pair().unwrap();
        std::fs::remove_file(&link).unwrap();
        std::os::unix::fs::symlink(second_slave.name().unwrap(), &link).unwrap();
        std::thread::sleep(Duration::from_millis(1200));
        second.write_all(lines(50).as_bytes()).unwrap();
        second.flush().unwrap();
        std::thread::sleep(Duration::from_millis(1000));
        drop(second_slave);
    });
    let summary = run_bounded(config);
    writer.join().unwrap();
    assert_eq!(summary.source.reopened, 1);
    // The header came before the unplug: the same reader (and tracker) goes on.
    assert_eq!((summary.source.samples, summary.samples_out), (100, 100));
    assert_eq!(summary.tracker.skipped_samples, 0);
}

#[test]
fn the_loop_hands_out_its_calibration_periodically() {
    let session = common::session(3.0, 5);
    let mut config = LiveConfig::new(SourceSpec::Memory(Arc::new(session), Pace::Speed(1.0)), vec![]);
    config.calibration_every_s = Some(0.05);
    let control = Control::new();
    let tracker = Tracker::new(otolith::Params::default()).unwrap();
    let worker = {
        let control = control.clone();
        std::thread::spawn(move || otolith_io::run_with(&config, control, tracker).unwrap())
    };
    let mut snapshots = 0;
    while !worker.is_finished() {
        std::thread::sleep(Duration::from_millis(20));
        snapshots += usize::from(control.take_calibration().is_some());
    }
    let (_, tracker) = worker.join().unwrap();
    // 3 s at one snapshot per 0.05 s, taken every 20 ms: most of them arrive.
    assert!(snapshots >= 20, "{snapshots} snapshots");
    assert!(tracker.calibration().validate().is_ok());
}
