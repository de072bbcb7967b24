//! The renderer's sensor noise: the standard normal samples of `rand_distr`'s
//! [`StandardNormal`] drawn from `ChaCha8Rng::seed_from_u64(seed)`, the same values in the
//! same order as a draw a pixel, made a buffer of generator words at a time.
//!
//! [`StandardNormal`] is a ziggurat: one 64-bit word gives a layer `i` (its low 8 bits) and
//! a uniform `u` in `[-1, 1)` (its high 52 bits), the candidate `x = u X[i]` is the sample
//! when `|x| < X[i + 1]` (about 99 % of words), and otherwise a slower path reads more
//! words. Drawn a pixel at a time that is some 25 scalar instructions a sample. Here the
//! words are drawn [`WORDS`] at a time, the candidate and its test computed for all of them
//! in a loop that vectorises (with gathers of the layer table on AVX-512), and a walk takes
//! the accepted candidates in order (16 at a time where all are) and hands any other word,
//! with the words after it, to [`StandardNormal`] itself, which then reads exactly the words
//! it would have read.
//!
//! The layer table `X` is `rand_distr`'s, which it does not export: it is read once from
//! [`StandardNormal`] by feeding it words whose candidate is exact (`u = -1/2`, so `x = -X[i] / 2`),
//! and the whole fast path is then checked against [`StandardNormal`] on a few thousand
//! words. If either step fails (a `rand_distr` that samples differently), every word goes
//! to [`StandardNormal`]: slower, never different. Tests check the stream against a plain
//! `StandardNormal.sample(&mut ChaCha8Rng)` loop, bit for bit, on every instruction set.

use std::sync::OnceLock;

use rand::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::motion::estimator::Isa;

/// Words drawn at a time (4 KB).
const WORDS: usize = 512;

/// `StandardNormal`'s uniform of a word, `u = 2 (1 + (w >> 12) 2^-52) - 3`: the exponent bits
/// of 2.
const EXPONENT_OF_TWO: u64 = 1024 << 52;

/// The sensor noise stream (see the module documentation).
#[derive(Debug, Clone)]
pub(super) struct NoiseStream {
    rng: ChaCha8Rng,
    buffer: Box<Buffer>,
    /// Words of `buffer` already used ([`WORDS`]: none left).
    used: usize,
    isa: Isa,
}

/// Words drawn from the generator and their fast-path samples.
#[derive(Debug, Clone)]
struct Buffer {
    /// The words as the generator's little-endian bytes (what `fill_bytes` gives: a whole
    /// number of words, so the same words as `next_u64` a word).
    bytes: [u8; 8 * WORDS],
    /// The candidate `x` of each word, as `f32`.
    candidate: [f32; WORDS],
    /// Whether [`StandardNormal`] takes the candidate with this word alone.
    accepted: [bool; WORDS],
}

impl NoiseStream {
    /// The stream of `ChaCha8Rng::seed_from_u64(seed)`.
    pub(super) fn new(seed: u64) -> Self {
        Self::with_isa(seed, Isa::detect())
    }

    /// The stream with the candidate loop compiled for `isa` (which must come from
    /// [`Isa::detect`]).
    fn with_isa(seed: u64, isa: Isa) -> Self {
        let buffer =
            Box::new(Buffer { bytes: [0; 8 * WORDS], candidate: [0.0; WORDS], accepted: [false; WORDS] });
        Self { rng: ChaCha8Rng::seed_from_u64(seed), buffer, used: WORDS, isa }
    }

    /// Fills `out` with the stream's next standard normal samples (`f32` of the `f64`
    /// sample), in order.
    pub(super) fn standard_normals(&mut self, out: &mut [f32]) {
        let Self { rng, buffer, used, isa } = self;
        let mut k = 0;
        while k < out.len() {
            if *used == WORDS {
                buffer.draw(rng, *isa);
                *used = 0;
            }
            // The accepted candidates up to the next other word or the end of the buffer:
            // 16 at a time (fixed-size copies, no call), then one at a time.
            let n = (WORDS - *used).min(out.len() - k);
            let accepted = &buffer.accepted[*used..*used + n];
            let candidate = &buffer.candidate[*used..*used + n];
            let to = &mut out[k..k + n];
            let mut run = 0;
            while run + 16 <= n && accepted[run..run + 16].iter().fold(true, |all, &a| all & a) {
                to[run..run + 16].copy_from_slice(&candidate[run..run + 16]);
                run += 16;
            }
            while run < n && accepted[run] {
                to[run] = candidate[run];
                run += 1;
            }
            k += run;
            *used += run;
            if k < out.len() && *used < WORDS {
                let mut words = Words { rng, buffer, used: *used, isa: *isa };
                let x: f64 = StandardNormal.sample(&mut words);
                out[k] = x as f32;
                k += 1;
                *used = words.used;
            }
        }
    }
}

impl Buffer {
    /// Word `k` (`k < WORDS`).
    #[inline(always)]
    fn word(&self, k: usize) -> u64 {
        let mut word = [0; 8];
        word.copy_from_slice(&self.bytes[8 * k..8 * k + 8]);
        u64::from_le_bytes(word)
    }

    /// Draws the next [`WORDS`] words (whole 64-bit words: the generator stays where a
    /// `next_u64` a word leaves it) and their candidates.
    #[cold]
    #[inline(never)]
    fn draw(&mut self, rng: &mut ChaCha8Rng, isa: Isa) {
        rng.fill_bytes(&mut self.bytes);
        let Some(table) = fast_path() else {
            self.accepted = [false; WORDS];
            return;
        };
        match isa {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Isa::Avx2Fma` is only ever produced by `Isa::detect` on a processor
            // that has AVX2 and FMA.
            Isa::Avx2Fma => unsafe { candidates_avx2(table, self) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Isa::Avx512` is only ever produced by `Isa::detect` on a processor
            // that has the features `candidates_avx512` enables.
            Isa::Avx512 => unsafe { candidates_avx512(table, self) },
            _ => candidates(table, self),
        }
    }
}

/// The stream's words from `used` on, as a generator for [`StandardNormal`]'s slow path
/// (drawing more when they run out). [`StandardNormal`] reads whole words only
/// (`next_u64`, also for its uniforms), which the fast-path check confirms.
struct Words<'a> {
    rng: &'a mut ChaCha8Rng,
    buffer: &'a mut Buffer,
    used: usize,
    isa: Isa,
}

impl RngCore for Words<'_> {
    /// The low half of the next word (not used by [`StandardNormal`]).
    fn next_u32(&mut self) -> u32 {
        self.next_u64() as u32
    }
    fn next_u64(&mut self) -> u64 {
        if self.used == WORDS {
            self.buffer.draw(self.rng, self.isa);
            self.used = 0;
        }
        let word = self.buffer.word(self.used);
        self.used += 1;
        word
    }
    /// Whole words, little-endian (not used by [`StandardNormal`]).
    fn fill_bytes(&mut self, dest: &mut [u8]) {
        for chunk in dest.chunks_mut(8) {
            chunk.copy_from_slice(&self.next_u64().to_le_bytes()[..chunk.len()]);
        }
    }
    fn try_fill_bytes(&mut self, dest: &mut [u8]) -> Result<(), rand::Error> {
        self.fill_bytes(dest);
        Ok(())
    }
}

/// `StandardNormal`'s fast path: `x = u X[i]`, taken when `|x| < limit[i]` (`X[i + 1]`, or
/// 0 where the table could not be read: those words take the slow path, which is exact).
#[derive(Debug)]
struct FastPath {
    x: [f64; 256],
    limit: [f64; 256],
}

/// The fast path read from [`StandardNormal`] once, `None` if it does not check.
fn fast_path() -> Option<&'static FastPath> {
    static TABLE: OnceLock<Option<FastPath>> = OnceLock::new();
    TABLE.get_or_init(read_fast_path).as_ref()
}

/// A generator that hands out `first`, then `then` for ever, counting the words.
struct Probe {
    first: u64,
    then: u64,
    count: usize,
    other_calls: bool,
}

impl RngCore for Probe {
    fn next_u32(&mut self) -> u32 {
        self.other_calls = true;
        0
    }
    fn next_u64(&mut self) -> u64 {
        self.count += 1;
        if self.count == 1 {
            self.first
        } else {
            self.then
        }
    }
    fn fill_bytes(&mut self, dest: &mut [u8]) {
        self.other_calls = true;
        dest.fill(0);
    }
    fn try_fill_bytes(&mut self, dest: &mut [u8]) -> Result<(), rand::Error> {
        self.fill_bytes(dest);
        Ok(())
    }
}

/// `StandardNormal`'s sample of the word `first` followed by `then` words, the words it
/// read, and whether it read anything but whole words.
fn probe(first: u64, then: u64) -> (f64, usize, bool) {
    let mut probe = Probe { first, then, count: 0, other_calls: false };
    let x: f64 = StandardNormal.sample(&mut probe);
    (x, probe.count, probe.other_calls)
}

/// Reads the layer table from [`StandardNormal`] and checks the fast path on words of a
/// seeded generator; `None` if anything does not match.
fn read_fast_path() -> Option<FastPath> {
    let mut x = [f64::NAN; 256];
    for (i, x) in x.iter_mut().enumerate() {
        // u = -1/2 (high bits 2^50): the candidate is -X[i] / 2, exactly. All-ones words
        // after it end the slow path's second test (a uniform just under 1) with the same
        // candidate where the fast one does not take it; layer 0's slow path is the tail,
        // which returns something else, so it must be taken at once.
        let (sample, count, other) = probe((1 << 62) | i as u64, u64::MAX);
        if !other && (count == 1 || (i > 0 && count == 2)) && sample.is_finite() && sample < 0.0 {
            *x = -2.0 * sample;
        }
    }
    let limit = std::array::from_fn(|i| match x.get(i + 1) {
        Some(&next) if next.is_finite() => next,
        _ => 0.0,
    });
    let table = FastPath { x, limit };
    // The check: every word the fast path takes gives StandardNormal's sample from that
    // word alone; and it takes most of them.
    let mut rng = ChaCha8Rng::seed_from_u64(0x5eed);
    let mut taken = 0;
    for _ in 0..4096 {
        let word = rng.next_u64();
        let (candidate, accepted) = table.candidate(word);
        if accepted {
            let (sample, count, other) = probe(word, u64::MAX);
            if other || count != 1 || sample.to_bits() != candidate.to_bits() {
                return None;
            }
            taken += 1;
        }
    }
    (taken > 4096 * 9 / 10).then_some(table)
}

impl FastPath {
    /// The candidate of `word` and whether it is taken (`NaN` table entries never are).
    #[inline(always)]
    fn candidate(&self, word: u64) -> (f64, bool) {
        let i = (word & 0xff) as usize;
        let u = f64::from_bits((word >> 12) | EXPONENT_OF_TWO) - 3.0;
        let x = u * self.x[i];
        (x, x.abs() < self.limit[i])
    }
}

/// The candidates of a buffer's words.
#[inline(always)]
fn candidates_body(table: &FastPath, buffer: &mut Buffer) {
    let Buffer { bytes, candidate, accepted } = buffer;
    for ((word, candidate), accepted) in
        bytes.chunks_exact(8).zip(candidate.iter_mut()).zip(accepted.iter_mut())
    {
        let mut bytes = [0; 8];
        bytes.copy_from_slice(word);
        let (x, taken) = table.candidate(u64::from_le_bytes(bytes));
        *candidate = x as f32;
        *accepted = taken;
    }
}

/// [`candidates_body`] for the compile target's instruction set.
fn candidates(table: &FastPath, buffer: &mut Buffer) {
    candidates_body(table, buffer)
}

/// [`candidates_body`] compiled with AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn candidates_avx2(table: &FastPath, buffer: &mut Buffer) {
    candidates_body(table, buffer)
}

/// [`candidates_body`] compiled with AVX-512 (gathers of the table).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma,avx512f,avx512vl,avx512bw,avx512dq")]
unsafe fn candidates_avx512(table: &FastPath, buffer: &mut Buffer) {
    candidates_body(table, buffer)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every instruction set this processor has.
    fn isas() -> Vec<Isa> {
        [Isa::Baseline, Isa::Avx2Fma, Isa::Avx512].into_iter().filter(|&isa| isa <= Isa::detect()).collect()
    }

    #[test]
    fn the_table_is_read_and_the_fast_path_takes_most_words() {
        let table = fast_path().expect("the fast path checks against StandardNormal");
        // Layers 0-254 are read (255's limit is X[256] = 0 in any case).
        assert!(table.x[..255].iter().all(|x| x.is_finite() && *x > 0.0));
        assert!(table.x.windows(2).take(254).all(|w| w[0] > w[1]), "layers decrease");
    }

    #[test]
    fn the_stream_equals_a_standard_normal_a_draw_on_every_instruction_set() {
        // Row lengths that do and do not divide the buffer, across several buffers, a
        // reseed, and enough samples (300 k) for a few hundred slow paths and tail samples.
        for isa in isas() {
            for (seed, row) in [(1u64, 256usize), (7, 1), (42, 333), (3, 640)] {
                let mut stream = NoiseStream::with_isa(seed, isa);
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                let mut out = vec![0f32; row];
                let mut tails = 0;
                for _ in 0..300_000 / row {
                    stream.standard_normals(&mut out);
                    for &n in &out {
                        let expected: f32 = StandardNormal.sample(&mut rng);
                        assert_eq!(n.to_bits(), expected.to_bits(), "{isa:?} seed {seed} row {row}");
                        tails += usize::from(n.abs() > 3.654);
                    }
                }
                assert!(tails > 10, "tail samples exercised: {tails}");
                // The generator is left where the plain draws leave it (up to the buffer).
                stream = NoiseStream::with_isa(seed + 1, isa);
                rng = ChaCha8Rng::seed_from_u64(seed + 1);
                stream.standard_normals(&mut out);
                let expected: Vec<f32> = (0..row).map(|_| StandardNormal.sample(&mut rng)).collect();
                assert_eq!(out, expected);
            }
        }
    }
}
