//! Rounds of marching: every probe's point of a round evaluated in batches,
//! by the tape each probe evaluates, and the segment tests of crawling rays.

use crate::lipschitz::Jet;
use crate::render::counting::CountingField;
use crate::render::field::Field;
use crate::render::tapes::{TapeId, TapeStore, FULL_TAPE};
use glam::DVec3;
use rayon::prelude::*;

/// Points per `eval_batch` call and per parallel work item.
pub(crate) const CHUNK: usize = 256;

/// Something that marches: it asks for f at one point per round and
/// consumes the value, or for a segment test of f over a box.
pub(crate) trait Probe: Send + Sync {
    /// Extra data every probe of a round shares.
    type Shared: Sync;
    /// The point at which f is wanted next (only called on live probes that
    /// want no [`segment`](Self::segment)).
    fn query(&self, shared: &Self::Shared) -> DVec3;
    /// Consumes f at the queried point.
    fn advance(&mut self, f: f64, shared: &Self::Shared);
    /// A box over which the probe wants a jet of f this round instead of a
    /// point value (none by default).
    fn segment(&self, shared: &Self::Shared) -> Option<[DVec3; 2]> {
        let _ = shared;
        None
    }
    /// Consumes what the segment test over the box [`segment`](Self::segment)
    /// gave found.
    fn advance_segment(&mut self, fact: &SegmentFact, shared: &Self::Shared) {
        let _ = (fact, shared);
        unreachable!("only a probe that asks for a segment gets a segment test");
    }
    /// The pruned tape the probe evaluates ([`FULL_TAPE`]: the field itself).
    fn tape(&self) -> TapeId {
        FULL_TAPE
    }
}

/// One round: every probe gets f at its query point. Points are gathered into
/// structure-of-arrays batches of [`CHUNK`] and evaluated in parallel.
pub(crate) fn eval_round<P: Probe>(field: &dyn Field, probes: &mut [P], shared: &P::Shared) {
    let tests = |boxes: &[[DVec3; 2]], out: &mut Vec<SegmentFact>| segment_facts(field, boxes, out);
    round_with(
        probes,
        shared,
        &|_, xs, ys, zs, out| field.eval_batch(xs, ys, zs, out),
        &tests,
    );
}

/// [`eval_round`] where each probe evaluates its own tape of `tapes`
/// (consecutive probes of one tape share a batch).
pub(crate) fn eval_round_by_tape<P: Probe>(
    field: &CountingField,
    tapes: &TapeStore,
    probes: &mut [P],
    shared: &P::Shared,
) {
    let tests = |boxes: &[[DVec3; 2]], out: &mut Vec<SegmentFact>| segment_facts(field, boxes, out);
    let eval = |id, xs: &[f64], ys: &[f64], zs: &[f64], out: &mut [f64]| match tapes.tape(id) {
        Some(tape) => field.eval_tape(tape, xs, ys, zs, out),
        None => field.eval_batch(xs, ys, zs, out),
    };
    if tapes.is_empty() || probes.len() <= CHUNK {
        round_with(probes, shared, &eval, &tests);
    } else {
        round_by_tape(probes, shared, &eval, &tests);
    }
}

/// Evaluates a batch of points of one tape.
type TapeEval<'a> = dyn Fn(TapeId, &[f64], &[f64], &[f64], &mut [f64]) + Sync + 'a;

/// Segment tests of f over boxes ([`segment_facts`]).
type SegmentsEval<'a> = dyn Fn(&[[DVec3; 2]], &mut Vec<SegmentFact>) + Sync + 'a;

/// What a segment test found of f over a segment's box.
#[derive(Clone, Copy, Debug)]
pub(crate) enum SegmentFact {
    /// f surely keeps one sign over the box (a sound interval says so).
    OneSigned,
    /// The jet of f over the box (unknown for a field without jets).
    Jet(Jet),
}

/// The segment tests of `boxes` into `out` (cleared first): a sound interval
/// over each box first, then one [`Field::segment_jets`] call for the boxes
/// it leaves open. Ahead of a crawling ray most boxes keep one sign (about
/// two thirds for 10 000 small blobs, 60 % for Clebsch's cubic), and an
/// interval costs a quarter to a fifth of a jet; where it proves one sign the
/// whole segment is free, all that the jet could have shown there.
pub(crate) fn segment_facts(field: &dyn Field, boxes: &[[DVec3; 2]], out: &mut Vec<SegmentFact>) {
    FACT_SCRATCH.with(|s| {
        let FactScratch { signs, open, jets } = &mut *s.borrow_mut();
        signs.clear();
        signs.resize(boxes.len(), false);
        field.one_signed(boxes, signs);
        open.clear();
        open.extend(boxes.iter().zip(signs.iter()).filter(|(_, &one)| !one).map(|(b, _)| *b));
        // A field without jets leaves them unknown: the probes then fall back.
        jets.clear();
        jets.resize(open.len(), Jet::unknown());
        if !open.is_empty() {
            field.segment_jets(open, jets);
        }
        let mut jets = jets.iter();
        out.clear();
        out.extend(signs.iter().map(|&one| match one {
            true => SegmentFact::OneSigned,
            false => SegmentFact::Jet(*jets.next().expect("a jet per open box")),
        }));
    });
}

/// Scratch of [`segment_facts`].
struct FactScratch {
    signs: Vec<bool>,
    open: Vec<[DVec3; 2]>,
    jets: Vec<Jet>,
}

thread_local! {
    /// One [`FactScratch`] per thread.
    static FACT_SCRATCH: std::cell::RefCell<FactScratch> =
        const { std::cell::RefCell::new(FactScratch { signs: Vec::new(), open: Vec::new(), jets: Vec::new() }) };
}

fn round_with<P: Probe>(probes: &mut [P], shared: &P::Shared, eval: &TapeEval, tests: &SegmentsEval) {
    if probes.len() <= CHUNK {
        // One batch: not worth a trip through the thread pool.
        eval_chunk(eval, tests, probes, shared);
    } else {
        probes
            .par_chunks_mut(CHUNK)
            .for_each(|chunk| eval_chunk(eval, tests, chunk, shared));
    }
}

/// [`round_with`] for probes of many tapes (pruned tapes): their points
/// are sorted by tape before they are batched, so each tape's points of
/// the round are evaluated in batches of up to [`CHUNK`] rather than in the
/// runs of a few that neighbouring probes form (prospero at 512x384: 5.4
/// points per call). The batch evaluator pays its per-op dispatch once per
/// call, which on long tapes ate most of what pruning saved. Every point is
/// evaluated on its own, so the values are the same bits as unsorted.
/// Probes are read and advanced in their own order, chunk by chunk (a ray's
/// state is a few hundred bytes: visited in tape order, each would be a
/// cache miss); only their points and values move in tape order.
fn round_by_tape<P: Probe>(probes: &mut [P], shared: &P::Shared, eval: &TapeEval, tests: &SegmentsEval) {
    let mut points = vec![DVec3::ZERO; probes.len()];
    let mut tapes = vec![SEGMENT; probes.len()];
    probes
        .par_chunks(CHUNK)
        .zip(points.par_chunks_mut(CHUNK).zip(tapes.par_chunks_mut(CHUNK)))
        .for_each(|(chunk, (points, tapes))| {
            for ((probe, p), t) in chunk.iter().zip(points).zip(tapes) {
                if probe.segment(shared).is_none() {
                    (*p, *t) = (probe.query(shared), probe.tape());
                }
            }
        });
    let order = by_tape(&tapes);
    let mut values = vec![0.0; order.len()];
    order
        .par_chunks(CHUNK)
        .zip(values.par_chunks_mut(CHUNK))
        .for_each(|(order, out)| {
            let mut xs = [0.0; CHUNK];
            let mut ys = [0.0; CHUNK];
            let mut zs = [0.0; CHUNK];
            for (j, &k) in order.iter().enumerate() {
                let p = points[k as usize];
                (xs[j], ys[j], zs[j]) = (p.x, p.y, p.z);
            }
            let n = order.len();
            eval_runs(eval, |j| tapes[order[j] as usize], &xs[..n], &ys[..n], &zs[..n], out);
        });
    // Each probe's value at its index (NaN for probes that want a segment).
    let mut by_probe = vec![f64::NAN; probes.len()];
    for (&k, &f) in order.iter().zip(&values) {
        by_probe[k as usize] = f;
    }
    probes
        .par_chunks_mut(CHUNK)
        .zip(by_probe.par_chunks(CHUNK).zip(tapes.par_chunks(CHUNK)))
        .for_each(|(chunk, (values, tapes))| {
            let mut segments = false;
            for ((probe, &f), &t) in chunk.iter_mut().zip(values).zip(tapes) {
                if t == SEGMENT {
                    segments = true;
                } else {
                    probe.advance(f, shared);
                }
            }
            if segments {
                segment_round(tests, chunk, shared);
            }
        });
}

/// In a round's tape list: the probe wants a segment test, no point value.
const SEGMENT: TapeId = TapeId::MAX;

/// The indices of the probes that want a point value (`tapes[k]` not
/// [`SEGMENT`]), by tape and then by index: a counting sort, as tape
/// numbers are small and dense.
fn by_tape(tapes: &[TapeId]) -> Vec<u32> {
    let wanted = || {
        tapes
            .iter()
            .enumerate()
            .filter(|(_, &t)| t != SEGMENT)
            .map(|(k, &t)| (t, k as u32))
    };
    let mut start = Vec::new();
    for (id, _) in wanted() {
        let id = id as usize;
        if start.len() <= id + 1 {
            start.resize(id + 2, 0);
        }
        start[id + 1] += 1;
    }
    for i in 1..start.len() {
        start[i] += start[i - 1];
    }
    let mut order = vec![0; start.last().copied().unwrap_or(0)];
    for (id, k) in wanted() {
        let slot = &mut start[id as usize];
        order[*slot] = k;
        *slot += 1;
    }
    order
}

/// Gathers the query points of at most [`CHUNK`] probes into arrays,
/// evaluates each run of probes of one tape in one call and hands the
/// values back; probes that want a segment get their tests in one call.
fn eval_chunk<P: Probe>(eval: &TapeEval, tests: &SegmentsEval, chunk: &mut [P], shared: &P::Shared) {
    let mut xs = [0.0; CHUNK];
    let mut ys = [0.0; CHUNK];
    let mut zs = [0.0; CHUNK];
    let mut out = [0.0; CHUNK];
    // `slot[j]`: the probe whose point is `j`th in the arrays.
    let mut slot = [0u16; CHUNK];
    let mut n = 0;
    let mut segments = false;
    for (k, probe) in chunk.iter().enumerate() {
        if probe.segment(shared).is_some() {
            segments = true;
            continue;
        }
        let p = probe.query(shared);
        (xs[n], ys[n], zs[n], slot[n]) = (p.x, p.y, p.z, k as u16);
        n += 1;
    }
    let tape_of = |j: usize| chunk[usize::from(slot[j])].tape();
    eval_runs(eval, tape_of, &xs[..n], &ys[..n], &zs[..n], &mut out[..n]);
    for (&k, &f) in slot[..n].iter().zip(&out[..n]) {
        chunk[usize::from(k)].advance(f, shared);
    }
    if segments {
        segment_round(tests, chunk, shared);
    }
}

/// Evaluates the points in runs of one tape (`tape_of(j)` is point `j`'s),
/// one `eval` call per run.
fn eval_runs(eval: &TapeEval, tape_of: impl Fn(usize) -> TapeId, xs: &[f64], ys: &[f64], zs: &[f64], out: &mut [f64]) {
    let mut start = 0;
    while start < xs.len() {
        let tape = tape_of(start);
        let end = (start + 1..xs.len()).find(|&j| tape_of(j) != tape).unwrap_or(xs.len());
        eval(
            tape,
            &xs[start..end],
            &ys[start..end],
            &zs[start..end],
            &mut out[start..end],
        );
        start = end;
    }
}

/// The segment tests of a chunk's probes that want one, in one call.
fn segment_round<P: Probe>(tests: &SegmentsEval, chunk: &mut [P], shared: &P::Shared) {
    SEGMENTS.with(|s| {
        let s = &mut *s.borrow_mut();
        s.probes.clear();
        s.boxes.clear();
        for (k, probe) in chunk.iter().enumerate() {
            if let Some(b) = probe.segment(shared) {
                s.probes.push(k);
                s.boxes.push(b);
            }
        }
        tests(&s.boxes, &mut s.facts);
        for (&k, fact) in s.probes.iter().zip(&s.facts) {
            chunk[k].advance_segment(fact, shared);
        }
    });
}

/// Scratch of a chunk's segment tests (rare: rays that crawl).
struct Segments {
    /// The probes asking, by index in the chunk.
    probes: Vec<usize>,
    /// Their boxes.
    boxes: Vec<[DVec3; 2]>,
    /// What their tests found.
    facts: Vec<SegmentFact>,
}

thread_local! {
    /// One [`Segments`] scratch per thread.
    static SEGMENTS: std::cell::RefCell<Segments> =
        const { std::cell::RefCell::new(Segments { probes: Vec::new(), boxes: Vec::new(), facts: Vec::new() }) };
}

/// Gradients of f at many points, in parallel.
pub(crate) fn gradients(field: &dyn Field, points: &[DVec3]) -> Vec<DVec3> {
    let mut out = vec![DVec3::ZERO; points.len()];
    points
        .par_chunks(64)
        .zip(out.par_chunks_mut(64))
        .for_each(|(p, o)| field.eval_grads(p, o));
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compile::compile_source;
    use crate::lipschitz::Rng;
    use crate::render::tape_field::TapeField;
    use std::sync::Mutex;

    #[test]
    fn segment_facts_are_intervals_first_then_jets() {
        // A blob set past a square root of x (unsound where x < 0), and a
        // plain quartic: boxes across the surface, off it, and across x = 0.
        for src in [
            "bounds [-2, -2, -2] .. [2, 2, 2]; blobs b { kernel wyvill; blob [0, 0, 0] radius 1; } surface b([sqrt(x), y, z]) - 0.5;",
            "bounds [-2, -2, -2] .. [2, 2, 2]; surface x^4 + y^4 + z^4 - 1;",
        ] {
            let surface = compile_source(src).expect("compiles");
            let field = TapeField::new(&surface);
            let mut rng = Rng::new(3);
            let mut boxes: Vec<[DVec3; 2]> = (0..300)
                .map(|_| {
                    let c = DVec3::from(rng.point([-1.5; 3], [1.5; 3]));
                    let w = 0.02 + 0.3 * rng.unit();
                    [c - w, c + w]
                })
                .collect();
            // Across x = 0 near the blob's centre (f jumps from 0.4 to -0.5).
            boxes.push([DVec3::new(-0.3, -0.1, -0.1), DVec3::new(0.01, 0.1, 0.1)]);
            let mut facts = Vec::new();
            segment_facts(&field, &boxes, &mut facts);
            let mut jets = vec![Jet::unknown(); boxes.len()];
            field.segment_jets(&boxes, &mut jets);
            let (mut one_signed, mut open) = (0, 0);
            for ((b, fact), jet) in boxes.iter().zip(&facts).zip(&jets) {
                match fact {
                    SegmentFact::OneSigned => {
                        one_signed += 1;
                        // f keeps one sign at every finite sample.
                        let signs: Vec<bool> = (0..200)
                            .map(|_| field.eval_grad(DVec3::from(rng.point(b[0].into(), b[1].into()))).0)
                            .filter(|f| f.is_finite())
                            .map(|f| f > 0.0)
                            .collect();
                        assert!(signs.windows(2).all(|w| w[0] == w[1]), "{src}: sign change in {b:?}");
                    }
                    SegmentFact::Jet(j) => {
                        open += 1;
                        assert_eq!(format!("{j:?}"), format!("{jet:?}"), "the jet of the box");
                    }
                }
            }
            assert!(one_signed > 0 && open > 0, "{src}: {one_signed} one-signed, {open} open");
        }
    }

    /// A probe on the x axis that records what it is given.
    struct Fake {
        tape: TapeId,
        x: f64,
        wants_segment: bool,
        value: Option<f64>,
        tests: u32,
    }

    impl Probe for Fake {
        type Shared = ();
        fn query(&self, _: &()) -> DVec3 {
            DVec3::new(self.x, 0.0, 0.0)
        }
        fn advance(&mut self, f: f64, _: &()) {
            assert!(self.value.is_none(), "one value per round");
            self.value = Some(f);
        }
        fn segment(&self, _: &()) -> Option<[DVec3; 2]> {
            (self.wants_segment && self.tests == 0).then_some([DVec3::ZERO, DVec3::ONE])
        }
        fn advance_segment(&mut self, _: &SegmentFact, _: &()) {
            self.tests += 1;
        }
        fn tape(&self) -> TapeId {
            self.tape
        }
    }

    fn probes() -> Vec<Fake> {
        // Neighbours on different tapes, as a small cone's rays are.
        (0..2000)
            .map(|k| Fake {
                tape: (k % 7) as TapeId,
                x: k as f64,
                wants_segment: k % 13 == 0,
                value: None,
                tests: 0,
            })
            .collect()
    }

    #[test]
    fn rounds_sorted_by_piece_give_each_probe_its_value_in_long_batches() {
        let calls = Mutex::new(Vec::new());
        let eval = |tape: TapeId, xs: &[f64], _: &[f64], _: &[f64], out: &mut [f64]| {
            calls.lock().unwrap().push(xs.len());
            for (o, &x) in out.iter_mut().zip(xs) {
                *o = 1000.0 * f64::from(tape) + x;
            }
        };
        let tests = |boxes: &[[DVec3; 2]], out: &mut Vec<SegmentFact>| {
            out.clear();
            out.resize(boxes.len(), SegmentFact::OneSigned);
        };
        let mut sorted = probes();
        round_by_tape(&mut sorted, &(), &eval, &tests);
        let sorted_calls = std::mem::take(&mut *calls.lock().unwrap());
        let mut unsorted = probes();
        round_with(&mut unsorted, &(), &eval, &tests);
        let unsorted_calls = calls.into_inner().unwrap();
        for (k, (a, b)) in sorted.iter().zip(&unsorted).enumerate() {
            if a.wants_segment {
                assert!(a.value.is_none() && a.tests == 1, "probe {k}: a test, no value");
            } else {
                assert_eq!(a.value, Some(1000.0 * (k % 7) as f64 + k as f64), "probe {k}");
            }
            assert_eq!((a.value, a.tests), (b.value, b.tests), "probe {k}: as unsorted");
        }
        // Sorted: a batch per tape per chunk at most (2000 points: 8 chunks,
        // 7 tapes); unsorted, every point is a batch of its own.
        let points = sorted.iter().filter(|p| !p.wants_segment).count();
        assert_eq!(sorted_calls.iter().sum::<usize>(), points);
        assert!(sorted_calls.len() <= 8 + 7, "{} calls", sorted_calls.len());
        assert_eq!(unsorted_calls.len(), points);
    }
}
