//! `satdata inspect FILE...`: what a recording holds (topics, types, counts, time range).

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use satdata::sources::robot::{Recording, RecordingInfo};

use super::Output;

/// Shows the topics, message types, counts and time range of recordings: MCAP files, ROS1 bags, ROS2 .db3
/// files and rosbag2 directories (.bag and .db3 need the `rosbags` feature and the rosbags Python package).
#[derive(Debug, Args)]
pub struct InspectCommand {
    /// Recording files or rosbag2 directories.
    #[arg(required = true)]
    files: Vec<PathBuf>,
}

pub fn run(cmd: &InspectCommand, out: &Output) -> anyhow::Result<ExitCode> {
    let mut infos = Vec::new();
    let mut failed = false;
    for path in &cmd.files {
        match Recording::open(path).and_then(|r| r.info()) {
            Ok(info) => {
                if !out.json {
                    print_info(&info, out);
                }
                infos.push(info);
            }
            Err(e) => {
                eprintln!("satdata: error: {e}");
                failed = true;
            }
        }
    }
    if out.json {
        out.json(&infos)?;
    }
    Ok(if failed {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    })
}

fn print_info(info: &RecordingInfo, out: &Output) {
    let mut what = vec![info.container.as_str().to_string()];
    if let Some(p) = &info.profile {
        what.push(format!("profile {p}"));
    }
    if !info.compression.is_empty() {
        what.push(format!("chunks: {}", info.compression.join(", ")));
    }
    what.push(if info.indexed {
        "counts from the index".into()
    } else {
        "counts from a full scan".into()
    });
    let span = match (info.start_ns, info.duration_s) {
        (Some(s), Some(d)) => format!("from {} for {d:.3} s", utc(s)),
        _ => "no messages".into(),
    };
    out.say(format!(
        "{}: {}; {} file(s), {} messages, {}",
        info.path,
        what.join(", "),
        info.files.len(),
        info.messages,
        span
    ));
    let wt = info
        .topics
        .iter()
        .map(|t| t.topic.len())
        .max()
        .unwrap_or(5)
        .max(5);
    let wy = info
        .topics
        .iter()
        .map(|t| t.msgtype.len())
        .max()
        .unwrap_or(4)
        .max(4);
    if info.topics.is_empty() {
        out.say("  (no topics)");
        return;
    }
    out.say(format!(
        "  {:wt$}  {:wy$}  {:8}  {:>9}  connections",
        "topic", "type", "encoding", "messages"
    ));
    for t in &info.topics {
        out.say(format!(
            "  {:wt$}  {:wy$}  {:8}  {:>9}  {}",
            t.topic, t.msgtype, t.encoding, t.messages, t.connections
        ));
    }
    for n in &info.notes {
        out.say(format!("  note: {n}"));
    }
}

/// `ns` since the epoch as an ISO 8601 UTC time with milliseconds.
fn utc(ns: u64) -> String {
    let secs = ns / 1_000_000_000;
    let ms = (ns % 1_000_000_000) / 1_000_000;
    let days = (secs / 86_400) as i64;
    let rem = secs % 86_400;
    // Civil date from days since 1970-01-01 (proleptic Gregorian calendar).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}.{ms:03}Z",
        rem / 3600,
        (rem % 3600) / 60,
        rem % 60
    )
}

#[cfg(test)]
mod tests {
    #[test]
    fn utc_dates() {
        assert_eq!(super::utc(0), "1970-01-01T00:00:00.000Z");
        assert_eq!(
            super::utc(1_700_000_000_123_000_000),
            "2023-11-14T22:13:20.123Z"
        );
        assert_eq!(
            super::utc(1_396_293_887_844_783_943),
            "2014-03-31T19:24:47.844Z"
        );
    }
}
