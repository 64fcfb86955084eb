//! The mutator of `tests/mutation.rs`: seeded mutants of real inputs (truncations, bit flips, splices,
//! inflated length fields) and a table of cases, one per parser, each run on copies of its input files.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};

use satdata::sources::Source;

/// xorshift64*: a fixed sequence for a fixed seed.
pub struct Rng(pub u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// The seed of a parser, changed by `SATDATA_MUTATION_SEED` for runs that explore further.
pub fn mix(seed: u64) -> u64 {
    let extra: u64 = std::env::var("SATDATA_MUTATION_SEED")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0);
    (seed ^ extra.wrapping_mul(0x9e37_79b9_7f4a_7c15)) | 1
}

/// Mutants per input file: `SATDATA_MUTATION_ITERS`, else 60.
pub fn iters() -> usize {
    std::env::var("SATDATA_MUTATION_ITERS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(60)
}

/// The mutants of `original`: truncations (every offset up to 1 KiB files, else 16 random ones), then
/// `n` of bit flips, splices and inflated 4- and 8-byte length fields.
pub fn mutants(original: &[u8], rng: &mut Rng, n: usize) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let len = original.len();
    if len <= 1024 {
        for k in 0..len {
            out.push((format!("truncated at {k}"), original[..k].to_vec()));
        }
    } else {
        for _ in 0..16 {
            let k = rng.below(len);
            out.push((format!("truncated at {k}"), original[..k].to_vec()));
        }
    }
    if len == 0 {
        return out;
    }
    const HUGE: [u64; 5] = [0xffff_ffff, 0x7fff_ffff, 0x8000_0000, 1 << 40, u64::MAX];
    for i in 0..n {
        let mut m = original.to_vec();
        let what = match i % 4 {
            0 => {
                let flips = 1 + rng.below(8);
                for _ in 0..flips {
                    let at = rng.below(len);
                    m[at] ^= 1 << rng.below(8);
                }
                format!("{flips} bit flips")
            }
            1 => {
                let a = rng.below(len);
                let l = 1 + rng.below((len - a).min(256));
                let b = rng.below(len);
                let piece = original[a..a + l].to_vec();
                let end = (b + l).min(len);
                m[b..end].copy_from_slice(&piece[..end - b]);
                format!("splice {a}+{l} to {b}")
            }
            2 if len >= 4 => {
                let at = rng.below(len - 3) & !3;
                let v = HUGE[rng.below(HUGE.len())] as u32;
                let bytes = if rng.below(2) == 0 {
                    v.to_le_bytes()
                } else {
                    v.to_be_bytes()
                };
                m[at..at + 4].copy_from_slice(&bytes);
                format!("u32 {v:#x} at {at}")
            }
            _ if len >= 8 => {
                let at = rng.below(len - 7) & !7;
                let v = HUGE[rng.below(HUGE.len())];
                m[at..at + 8].copy_from_slice(&v.to_le_bytes());
                format!("u64 {v:#x} at {at}")
            }
            _ => {
                m.truncate(len / 2);
                "halved".into()
            }
        };
        out.push((what, m));
    }
    out
}

/// Counts of one parser's run.
#[derive(Default)]
pub struct Tally {
    /// Inputs tried.
    pub inputs: usize,
    /// Inputs the parser refused with an error.
    pub errors: usize,
    /// Panics, and errors that name no file.
    pub failures: Vec<String>,
}

impl Tally {
    /// Adds `other`'s counts.
    pub fn add(&mut self, other: Tally) {
        self.inputs += other.inputs;
        self.errors += other.errors;
        self.failures.extend(other.failures);
    }
}

/// Copies `src` (a file or a directory) to `dst`.
fn copy_tree(src: &Path, dst: &Path) {
    if src.is_dir() {
        std::fs::create_dir_all(dst).unwrap();
        for e in std::fs::read_dir(src).unwrap() {
            let e = e.unwrap();
            copy_tree(&e.path(), &dst.join(e.file_name()));
        }
    } else {
        std::fs::copy(src, dst).unwrap();
        let mut perm = std::fs::metadata(dst).unwrap().permissions();
        #[allow(clippy::permissions_set_readonly_false)]
        perm.set_readonly(false);
        std::fs::set_permissions(dst, perm).unwrap();
    }
}

/// A parser under test: takes the (copied) input, returns its error as text.
pub type Parse<'a> = &'a dyn Fn(&Path) -> Result<(), String>;

/// One parser's entry of a mutation table: which files of which input it mutates, with which seed.
pub struct Case<'a> {
    /// The parser's name in the printed counts.
    pub parser: &'a str,
    /// The input: a file or a directory, copied to a scratch directory under its own name.
    pub template: PathBuf,
    /// The files to mutate, relative to `template` (`""`: the template itself).
    pub files: Vec<String>,
    /// The seed of its mutants (see [`mix`]).
    pub seed: u64,
    /// What reads the input.
    pub parse: Parse<'a>,
}

impl<'a> Case<'a> {
    /// The entry of `parser` on `files` of `template`.
    pub fn new(
        parser: &'a str,
        template: impl Into<PathBuf>,
        files: &[&str],
        seed: u64,
        parse: Parse<'a>,
    ) -> Self {
        Case {
            parser,
            template: template.into(),
            files: files.iter().map(|f| f.to_string()).collect(),
            seed,
            parse,
        }
    }

    /// Mutates each of the files (in a copy of the template) and runs the parser on the copy. An error
    /// must name the input or the mutated file; a panic is a failure.
    pub fn run(&self) -> Tally {
        let parser = self.parser;
        let scratch = tempfile::tempdir().unwrap();
        let name = self.template.file_name().unwrap();
        let copy = scratch.path().join(name);
        copy_tree(&self.template, &copy);
        // The unmutated input must read: otherwise every mutant could fail for a reason of its own (a
        // missing Python module, a wrong path) and the table would pass without testing the parser.
        if let Err(e) = (self.parse)(&copy) {
            panic!(
                "{parser}: the unmutated input {} does not read: {e}",
                self.template.display()
            );
        }
        let mut rng = Rng(mix(self.seed));
        let mut t = Tally::default();
        for rel in &self.files {
            let target = if rel.is_empty() {
                copy.clone()
            } else {
                copy.join(rel)
            };
            let original = std::fs::read(&target).unwrap();
            let file_name = target.file_name().unwrap().to_string_lossy().into_owned();
            for (what, bytes) in mutants(&original, &mut rng, iters()) {
                std::fs::write(&target, &bytes).unwrap();
                t.inputs += 1;
                match catch_unwind(AssertUnwindSafe(|| (self.parse)(&copy))) {
                    Err(_) => t
                        .failures
                        .push(format!("{parser}: {file_name}: {what}: panicked")),
                    Ok(Err(e)) => {
                        t.errors += 1;
                        if !e.contains(&*name.to_string_lossy()) && !e.contains(&file_name) {
                            t.failures.push(format!(
                                "{parser}: {file_name}: {what}: the error names no file: {e}"
                            ));
                        }
                    }
                    Ok(Ok(())) => {}
                }
            }
            std::fs::write(&target, &original).unwrap();
        }
        t
    }
}

/// Runs every case of a table (printing each one's counts when there are several), then [`finish`]es
/// with the sum.
pub fn run_table(what: &str, cases: &[Case]) {
    let mut all = Tally::default();
    for case in cases {
        let t = case.run();
        if cases.len() > 1 {
            println!(
                "MUTATION {} inputs={} errors={}",
                case.parser, t.inputs, t.errors
            );
        }
        all.add(t);
    }
    finish(what, all);
}

/// Prints the counts (`MUTATION what inputs=... errors=... failures=...`) and fails on any failure.
pub fn finish(what: &str, t: Tally) {
    println!(
        "MUTATION {what} inputs={} errors={} failures={}",
        t.inputs,
        t.errors,
        t.failures.len()
    );
    assert!(t.inputs > 0);
    assert!(
        t.failures.is_empty(),
        "{} of {} inputs failed:\n{}",
        t.failures.len(),
        t.inputs,
        t.failures[..t.failures.len().min(20)].join("\n")
    );
}

/// Lists and loads every unit of a source; the first error (else success).
pub fn load_all(source: &dyn Source) -> Result<(), String> {
    let keys = source.list().map_err(|e| e.to_string())?;
    let mut first = Ok(());
    for k in keys {
        if let Err(e) = source.load(&k)
            && first.is_ok()
        {
            first = Err(e.to_string());
        }
    }
    first
}

/// The first file in `dir` whose name ends with `suffix`, if any.
pub fn first_file(dir: &Path, suffix: &str) -> Option<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .find(|n| n.ends_with(suffix))
}
