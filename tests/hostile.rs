//! Tiny hostile files that claim huge sizes: each is refused with an error naming the file and the field,
//! before anything is allocated from the claim (the process would abort on an 8 TB allocation otherwise).
//! Each parser's lies are a table: the hostile input, where it is caught, and what the error must name.

mod common;

use std::io::Write;
use std::path::Path;

use common::refused;
use satdata::sources::human::pickle;
use satdata::sources::sim::zarr::{ZarrError, ZarrStore};

/// Where a zarr array's lie is caught: opening the array (its metadata), or reading it whole as f64 or
/// f32 (its shape or chunks).
#[derive(Clone, Copy)]
enum At {
    Open,
    ReadF64,
    ReadF32,
}

/// Opens `data/action` of `zs` and, for a read, reads it whole (the open must succeed then); the result
/// of the stage named.
fn zarr_result(zs: &ZarrStore, at: At) -> Result<(), ZarrError> {
    if let At::Open = at {
        return zs.array("data/action").map(|_| ());
    }
    let arr = zs.array("data/action").unwrap();
    match at {
        At::ReadF64 => arr.read_all::<f64>().map(|_| ()),
        _ => arr.read_all::<f32>().map(|_| ()),
    }
}

/// Runs a zarr table: each metadata document (written by `store`) must be refused at its stage with
/// an error that contains every needle.
fn zarr_table(dir: &Path, store: fn(&Path, &str) -> ZarrStore, cases: &[(&str, At, &[&str])]) {
    for (meta, at, needles) in cases {
        refused(zarr_result(&store(dir, meta), *at), needles);
    }
}

fn zarr_store(dir: &Path, zarray: &str) -> ZarrStore {
    std::fs::write(dir.join(".zgroup"), r#"{"zarr_format": 2}"#).unwrap();
    let a = dir.join("data/action");
    std::fs::create_dir_all(&a).unwrap();
    std::fs::write(a.join(".zarray"), zarray).unwrap();
    ZarrStore::open(dir).unwrap()
}

#[test]
fn zarr_shapes_and_chunks_that_claim_terabytes_are_refused() {
    let d = tempfile::tempdir().unwrap();
    zarr_table(
        d.path(),
        zarr_store,
        &[
            // The issue's 100-byte `.zarray`: shape 1e12, missing chunks read as the fill value.
            (
                r#"{"zarr_format":2,"shape":[1000000000000],"chunks":[1000],"dtype":"<f8","fill_value":0.0,"compressor":null,"filters":null,"order":"C"}"#,
                At::ReadF64,
                &[".zarray", "shape", "memory budget"],
            ),
            // One chunk of 1e12 elements.
            (
                r#"{"zarr_format":2,"shape":[10],"chunks":[1000000000000],"dtype":"<f4","fill_value":0,"compressor":null,"order":"C"}"#,
                At::Open,
                &["chunks", "memory budget"],
            ),
            // A shape whose product overflows 64 bits.
            (
                r#"{"zarr_format":2,"shape":[4294967296,4294967296,4294967296],"chunks":[1,1,1],"dtype":"<f8","fill_value":0,"compressor":null,"order":"C"}"#,
                At::Open,
                &["overflows"],
            ),
        ],
    );
}

#[test]
fn zarr_chunks_that_decompress_beyond_their_shape_are_refused() {
    let d = tempfile::tempdir().unwrap();
    // A zlib chunk of 16 bytes' shape that inflates to 64 MiB of zeros (a 64 KB file).
    let zs = zarr_store(
        d.path(),
        r#"{"zarr_format":2,"shape":[4],"chunks":[4],"dtype":"<f4","fill_value":0,"compressor":{"id":"zlib","level":9},"order":"C"}"#,
    );
    let mut enc = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::best());
    enc.write_all(&vec![0u8; 64 << 20]).unwrap();
    std::fs::write(d.path().join("data/action/0"), enc.finish().unwrap()).unwrap();
    refused(
        zarr_result(&zs, At::ReadF32),
        &["chunk 0 is corrupt", "expected 16"],
    );
    // A Blosc header (c-blosc's 16-byte layout: version, versionlz, flags, typesize, nbytes, blocksize,
    // cbytes) that claims 1 GiB for the same 16-byte chunk.
    let zs = zarr_store(
        d.path(),
        r#"{"zarr_format":2,"shape":[4],"chunks":[4],"dtype":"<f4","fill_value":0,"compressor":{"id":"blosc","cname":"lz4","clevel":5,"shuffle":1},"order":"C"}"#,
    );
    let mut frame = vec![2u8, 1, 0x03, 4];
    frame.extend_from_slice(&(1u32 << 30).to_le_bytes());
    frame.extend_from_slice(&(1u32 << 16).to_le_bytes());
    frame.extend_from_slice(&32u32.to_le_bytes());
    frame.resize(32, 0);
    std::fs::write(d.path().join("data/action/0"), frame).unwrap();
    refused(zarr_result(&zs, At::ReadF32), &["data/action", "chunk 0"]);
}

fn zarr3_store(dir: &Path, zarr_json: &str) -> ZarrStore {
    std::fs::write(
        dir.join("zarr.json"),
        r#"{"zarr_format": 3, "node_type": "group"}"#,
    )
    .unwrap();
    let a = dir.join("data/action");
    std::fs::create_dir_all(&a).unwrap();
    std::fs::write(a.join("zarr.json"), zarr_json).unwrap();
    ZarrStore::open(dir).unwrap()
}

/// A zarr v3 array's metadata with this shape, chunk shape and codec list.
fn zarr3_json(shape: &str, chunks: &str, codecs: &str) -> String {
    format!(
        r#"{{"zarr_format":3,"node_type":"array","shape":{shape},"data_type":"float32",
            "chunk_grid":{{"name":"regular","configuration":{{"chunk_shape":{chunks}}}}},
            "chunk_key_encoding":{{"name":"default","configuration":{{"separator":"/"}}}},
            "fill_value":0.0,"codecs":{codecs}}}"#
    )
}

const BYTES_ZSTD: &str = r#"[{"name":"bytes","configuration":{"endian":"little"}},{"name":"zstd","configuration":{"level":0,"checksum":false}}]"#;

#[test]
fn zarr_v3_metadata_that_claims_terabytes_or_unsupported_codecs_is_refused() {
    let d = tempfile::tempdir().unwrap();
    zarr_table(
        d.path(),
        zarr3_store,
        &[
            (
                &zarr3_json("[1000000000000]", "[1000]", BYTES_ZSTD),
                At::ReadF32,
                &["zarr.json", "shape", "memory budget"],
            ),
            (
                &zarr3_json("[10]", "[1000000000000]", BYTES_ZSTD),
                At::Open,
                &["chunks", "memory budget"],
            ),
            (
                &zarr3_json("[4294967296,4294967296,4294967296]", "[1,1,1]", BYTES_ZSTD),
                At::Open,
                &["overflows"],
            ),
            // Sharding is not among the codecs satdata hands to zarrs: a clear error, not zarrs' plugin
            // lookup.
            (
                &zarr3_json(
                    "[4]",
                    "[4]",
                    r#"[{"name":"sharding_indexed","configuration":{"chunk_shape":[2],"codecs":[{"name":"bytes"}],"index_codecs":[{"name":"bytes"}]}}]"#,
                ),
                At::Open,
                &["data/action", "`codecs`", "sharding"],
            ),
        ],
    );
}

#[test]
fn zarr_v3_zstd_chunks_that_decompress_beyond_their_shape_are_refused() {
    let d = tempfile::tempdir().unwrap();
    let zs = zarr3_store(d.path(), &zarr3_json("[4]", "[4]", BYTES_ZSTD));
    // 64 MiB of zeros in a few KB of zstd, for a 16-byte chunk (c/0).
    std::fs::create_dir_all(d.path().join("data/action/c")).unwrap();
    let bomb = zstd::bulk::compress(&vec![0u8; 64 << 20], 19).unwrap();
    assert!(bomb.len() < 64 << 10);
    std::fs::write(d.path().join("data/action/c/0"), bomb).unwrap();
    refused(
        zarr_result(&zs, At::ReadF32),
        &["data/action", "chunk c/0 is corrupt", "expected 16"],
    );
    // A frame without a content size (streamed) is bounded too.
    let mut enc = zstd::stream::write::Encoder::new(Vec::new(), 3).unwrap();
    enc.include_contentsize(false).unwrap();
    enc.write_all(&vec![0u8; 8 << 20]).unwrap();
    std::fs::write(d.path().join("data/action/c/0"), enc.finish().unwrap()).unwrap();
    refused(
        zarr_result(&zs, At::ReadF32),
        &["chunk c/0 is corrupt", "expected 16"],
    );
    // And a good chunk reads.
    let good: Vec<u8> = [1.0f32, 2.0, 3.0, 4.0]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    std::fs::write(
        d.path().join("data/action/c/0"),
        zstd::bulk::compress(&good, 3).unwrap(),
    )
    .unwrap();
    let v: Vec<f32> = zs.array("data/action").unwrap().read_all().unwrap();
    assert_eq!(v, [1.0, 2.0, 3.0, 4.0]);
}

/// A `.npy` file with this header dict and `data` after it (format 1.0, padded to 64 bytes).
fn npy_with_header(dict: &str, data: &[u8]) -> Vec<u8> {
    let mut header = dict.to_string();
    while !(10 + header.len() + 1).is_multiple_of(64) {
        header.push(' ');
    }
    header.push('\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    out.extend_from_slice(data);
    out
}

#[test]
fn npy_and_npz_shapes_are_checked_against_the_file() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("positions.npy");
    for (dict, needles) in [
        (
            "{'descr': '<f8', 'fortran_order': False, 'shape': (1000000000000, 24), }",
            &["positions.npy", "needs 192000000000000 bytes"],
        ),
        (
            "{'descr': '<f4', 'fortran_order': False, 'shape': (4294967296, 4294967296, 4294967296), }",
            &["positions.npy", "overflows"],
        ),
    ] {
        std::fs::write(&p, npy_with_header(dict, &[0; 8])).unwrap();
        refused(satdata::npy_format::read(&p), needles);
    }
    // A well-formed one still reads.
    std::fs::write(
        &p,
        npy_with_header(
            "{'descr': '<f8', 'fortran_order': False, 'shape': (2,), }",
            &[0; 16],
        ),
    )
    .unwrap();
    assert_eq!(
        satdata::npy_format::read(&p).unwrap().values,
        vec![0.0, 0.0]
    );

    // The same lie inside an npz archive.
    let z = d.path().join("hand.npz");
    let mut zip = zip::ZipWriter::new(std::fs::File::create(&z).unwrap());
    zip.start_file("pose.npy", zip::write::SimpleFileOptions::default())
        .unwrap();
    zip.write_all(&npy_with_header(
        "{'descr': '<f8', 'fortran_order': False, 'shape': (1000000000000, 48), }",
        &[0; 8],
    ))
    .unwrap();
    zip.finish().unwrap();
    refused(
        satdata::sources::human::mano::read_npz(&z),
        &["hand.npz", "pose"],
    );
}

/// `L0 = []`, then `L_{k+1} = [L_k, L_k]` by memo references (protocol 2 opcodes as CPython's
/// `pickletools` documents them: EMPTY_LIST `]`, BINPUT `q`, MARK `(`, BINGET `h`, LIST `l`, STOP `.`).
fn memo_bomb(levels: u8) -> Vec<u8> {
    let mut p = vec![0x80, 2, b']', b'q', 0];
    for k in 0..levels {
        p.extend_from_slice(&[b'(', b'h', k, b'h', k, b'l', b'q', k + 1]);
    }
    p.push(b'.');
    p
}

#[test]
fn pickles_that_expand_by_memo_copies_are_refused() {
    // 2^64 lists from 500 bytes.
    refused(
        pickle::parse(&memo_bomb(64)),
        &["the pickle decodes to more than"],
    );
    // Inside an ARCTIC-style object .npy: the error names the file.
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("s01_box.mano.npy");
    std::fs::write(
        &p,
        npy_with_header(
            "{'descr': '|O', 'fortran_order': False, 'shape': (), }",
            &memo_bomb(64),
        ),
    )
    .unwrap();
    refused(
        satdata::sources::human::mano::read_arctic(
            &p,
            30.0,
            &Default::default(),
            true,
            &[
                satdata::sources::human::hand_model::Side::Right,
                satdata::sources::human::hand_model::Side::Left,
            ],
        ),
        &["s01_box.mano.npy", "more than"],
    );
    // A small nesting decodes.
    assert!(pickle::parse(&memo_bomb(3)).is_ok());
}

/// An MCAP record: opcode, u64 length, content.
fn record(op: u8, content: &[u8]) -> Vec<u8> {
    let mut r = vec![op];
    r.extend_from_slice(&(content.len() as u64).to_le_bytes());
    r.extend_from_slice(content);
    r
}

fn mcap_string(s: &str) -> Vec<u8> {
    let mut b = (s.len() as u32).to_le_bytes().to_vec();
    b.extend_from_slice(s.as_bytes());
    b
}

/// A ros2 MCAP file of one chunk record with this content, `gap` zero bytes after it, then Data End and
/// Footer. Records as the MCAP specification lays them out: Header (0x01), Chunk (0x06), Data End (0x0F),
/// Footer (0x02), between the magic bytes.
fn mcap_with_chunk(chunk: &[u8], gap: usize) -> Vec<u8> {
    let magic = b"\x89MCAP0\r\n";
    let mut f = magic.to_vec();
    let mut header = mcap_string("ros2");
    header.extend(mcap_string("hostile"));
    f.extend(record(0x01, &header));
    f.extend(record(0x06, chunk));
    f.extend(vec![0u8; gap]);
    f.extend(record(0x0f, &0u32.to_le_bytes()));
    let mut footer = vec![0u8; 16];
    footer.extend_from_slice(&0u32.to_le_bytes());
    f.extend(record(0x02, &footer));
    f.extend_from_slice(magic);
    f
}

/// Writes `bytes` as `name` in a scratch directory and reads it as a recording; the read's error must
/// contain every needle.
fn mcap_refused(name: &str, bytes: Vec<u8>, needles: &[&str]) {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join(name);
    std::fs::write(&p, bytes).unwrap();
    let rec = satdata::sources::robot::recording::Recording::open(&p).unwrap();
    refused(rec.read(&Default::default()), needles);
}

#[test]
fn mcap_chunks_that_claim_exabytes_are_refused() {
    let mut chunk = Vec::new();
    chunk.extend_from_slice(&0u64.to_le_bytes()); // message_start_time
    chunk.extend_from_slice(&0u64.to_le_bytes()); // message_end_time
    chunk.extend_from_slice(&(1u64 << 62).to_le_bytes()); // uncompressed_size
    chunk.extend_from_slice(&0u32.to_le_bytes()); // uncompressed_crc
    chunk.extend(mcap_string("zstd"));
    chunk.extend_from_slice(&4u64.to_le_bytes()); // records length
    chunk.extend_from_slice(&[0x28, 0xb5, 0x2f, 0xfd]);
    mcap_refused(
        "hostile.mcap",
        mcap_with_chunk(&chunk, 0),
        &["hostile.mcap", "uncompressed_size", "memory budget"],
    );
}

fn png_chunk(kind: &[u8; 4], data: &[u8]) -> Vec<u8> {
    let mut c = (data.len() as u32).to_be_bytes().to_vec();
    c.extend_from_slice(kind);
    c.extend_from_slice(data);
    let mut crc = flate2::Crc::new();
    crc.update(kind);
    crc.update(data);
    c.extend_from_slice(&crc.sum().to_be_bytes());
    c
}

#[test]
fn depth_pngs_that_claim_gigapixels_are_refused() {
    // IHDR (PNG specification): width, height, bit depth 16, colour type 0 (grey), compression, filter,
    // interlace.
    let mut ihdr = 65_535u32.to_be_bytes().to_vec();
    ihdr.extend_from_slice(&65_535u32.to_be_bytes());
    ihdr.extend_from_slice(&[16, 0, 0, 0, 0]);
    let mut png = b"\x89PNG\r\n\x1a\n".to_vec();
    png.extend(png_chunk(b"IHDR", &ihdr));
    png.extend(png_chunk(
        b"IDAT",
        &[0x78, 0x9c, 0x03, 0x00, 0x00, 0x00, 0x00, 0x01],
    ));
    png.extend(png_chunk(b"IEND", &[]));
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("depth_000.png");
    std::fs::write(&p, png).unwrap();
    refused(
        satdata::sources::human::depth::read_depth_png(&p),
        &["depth_000.png"],
    );
}

#[test]
fn the_memory_budget_is_configurable_from_the_command_line() {
    // A valid 16 MB array, refused under a 1 MiB budget with the file and field named; the run goes on
    // and reports it as the episode's failure.
    let d = tempfile::tempdir().unwrap();
    let ep = d.path().join("ep");
    std::fs::create_dir_all(&ep).unwrap();
    std::fs::write(
        ep.join("episode.json"),
        r#"{"embodiment": "xhand_right", "joint_names": ["right_hand_thumb_bend_joint"]}"#,
    )
    .unwrap();
    let n = 2_000_000usize;
    let mut data = Vec::with_capacity(n * 8);
    for k in 0..n {
        data.extend_from_slice(&(k as f64 / 30.0).to_le_bytes());
    }
    let dict = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': ({n},), }}");
    std::fs::write(ep.join("timestamps.npy"), npy_with_header(&dict, &data)).unwrap();
    std::fs::write(ep.join("positions.npy"), npy_with_header(&dict, &data)).unwrap();
    let out = d.path().join("out");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_satdata"))
        .args(["ingest", "npy"])
        .arg(&ep)
        .arg("--out")
        .arg(&out)
        .args(["--memory-budget", "1", "--json"])
        .output()
        .unwrap();
    let all = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(o.status.code().is_some(), "killed by a signal: {all}");
    assert!(
        all.contains("timestamps.npy") && all.contains("memory budget"),
        "{all}"
    );
}

#[test]
fn an_mcap_record_longer_than_its_uncompressed_chunk_is_an_error() {
    // An uncompressed chunk whose one record claims 100 bytes while the chunk holds 9: mcap 0.26
    // subtracts past zero here (found by tests/mutation.rs on a rosbag2 test file).
    let mut inner = vec![0x03u8];
    inner.extend_from_slice(&100u64.to_le_bytes());
    let mut chunk = Vec::new();
    chunk.extend_from_slice(&0u64.to_le_bytes());
    chunk.extend_from_slice(&0u64.to_le_bytes());
    chunk.extend_from_slice(&(inner.len() as u64).to_le_bytes());
    chunk.extend_from_slice(&0u32.to_le_bytes());
    chunk.extend(mcap_string(""));
    chunk.extend_from_slice(&(inner.len() as u64).to_le_bytes());
    chunk.extend(inner);
    mcap_refused(
        "overlong.mcap",
        mcap_with_chunk(&chunk, 256),
        &["overlong.mcap"],
    );
}
