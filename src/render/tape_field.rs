//! A compiled [`Surface`] as a [`Field`], and its scene settings as a [`Scene`].

use crate::compile::{Paint, Part, ShadowSpec, Surface, Tint};
use crate::eval::{
    eval_grad_with_registers, eval_grads_with_registers, eval_with_registers, run_lanes, BatchEval, Grad,
    GradRegisters, SoundInterval, TapeValue,
};
use crate::interval::Interval;
use crate::lipschitz::{Jet, JetEval, JetLanes};
use crate::prune::{Pruned, Pruner};
use crate::render::field::Field;
use crate::render::setup::camera::Camera;
use crate::render::setup::framing::surface_framing;
use crate::render::setup::options::{Shadows, DEFAULT_OCCLUSION_REACH};
use crate::render::setup::scene::{ColorField, Finish, Light, Scene};
use crate::tape::Tape;
use glam::DVec3;
use std::cell::RefCell;

thread_local! {
    /// One batch register file per thread, reused across calls and tapes.
    static BATCH_REGS: RefCell<Vec<f64>> = const { RefCell::new(Vec::new()) };
    /// One gradient register file per thread.
    static GRAD_REGS: RefCell<Vec<Grad>> = const { RefCell::new(Vec::new()) };
    /// One batch gradient evaluation's scratch per thread.
    static GRAD_BATCH: RefCell<GradBatch> = RefCell::new(GradBatch {
        regs: GradRegisters::default(),
        xs: Vec::new(),
        ys: Vec::new(),
        zs: Vec::new(),
        grads: Vec::new(),
    });
    /// One pruner's scratch space per thread.
    static PRUNER: RefCell<Pruner> = RefCell::new(Pruner::new());
    /// One scratch space of jets over boxes per thread.
    static JET_LANES: RefCell<JetLanes> = RefCell::new(JetLanes::default());
    /// One scratch space of sound intervals over boxes per thread.
    static SIGN_LANES: RefCell<SignLanes> = const { RefCell::new(SignLanes { regs: Vec::new(), boxes: Vec::new(), values: Vec::new() }) };
}

/// Scratch of [`TapeField::one_signed`]: registers of all lanes, the boxes
/// and the results.
struct SignLanes {
    regs: Vec<SoundInterval>,
    boxes: Vec<[Interval; 3]>,
    values: Vec<SoundInterval>,
}

/// Scratch of [`eval_tape_grads`]: registers, the points by axis and the
/// results.
struct GradBatch {
    regs: GradRegisters,
    xs: Vec<f64>,
    ys: Vec<f64>,
    zs: Vec<f64>,
    grads: Vec<Grad>,
}

/// f and its gradient at `p` by `tape`, in the calling thread's register file.
pub(crate) fn eval_tape_grad(tape: &Tape, p: DVec3) -> (f64, DVec3) {
    let g = GRAD_REGS.with(|r| eval_grad_with_registers(tape, &mut r.borrow_mut(), p.to_array()));
    (g.v, DVec3::from(g.d))
}

/// The gradients of `tape` at `points` into `out`, by the batch gradient
/// evaluator in the calling thread's scratch (in batches of
/// [`BATCH`](crate::eval::BATCH) points, 2x to 4x as fast as the op-by-op lanes of [`Grad`] on polynomial and CSG tapes
/// and Prospero, 1.4x on noise and blob sets: `GradRegisters`).
pub(crate) fn eval_tape_grads(tape: &Tape, points: &[DVec3], out: &mut [DVec3]) {
    GRAD_BATCH.with(|l| {
        let GradBatch {
            regs,
            xs,
            ys,
            zs,
            grads,
        } = &mut *l.borrow_mut();
        for (a, v) in [&mut *xs, &mut *ys, &mut *zs].into_iter().enumerate() {
            v.clear();
            v.extend(points.iter().map(|p| p[a]));
        }
        grads.clear();
        grads.resize(points.len(), Grad::default());
        eval_grads_with_registers(tape, regs, xs, ys, zs, grads);
        for (o, g) in out.iter_mut().zip(grads.iter()) {
            *o = DVec3::from(g.d);
        }
    });
}

/// Evaluates `tape` at the points in the calling thread's register file.
pub(crate) fn eval_tape_batch(tape: &Tape, xs: &[f64], ys: &[f64], zs: &[f64], out: &mut [f64]) {
    BATCH_REGS.with(|r| eval_with_registers(tape, &mut r.borrow_mut(), xs, ys, zs, out));
}

/// The tape of a surface over its bounds box, for the tracers.
pub struct TapeField<'a> {
    tape: &'a Tape,
    lo: DVec3,
    hi: DVec3,
}

impl<'a> TapeField<'a> {
    /// The field of `surface` over its bounds box.
    pub fn new(surface: &'a Surface) -> Self {
        TapeField {
            tape: &surface.tape,
            lo: DVec3::from(surface.bounds.lo),
            hi: DVec3::from(surface.bounds.hi),
        }
    }
}

impl Field for TapeField<'_> {
    fn bounds(&self) -> (DVec3, DVec3) {
        (self.lo, self.hi)
    }

    fn eval_batch(&self, xs: &[f64], ys: &[f64], zs: &[f64], out: &mut [f64]) {
        eval_tape_batch(self.tape, xs, ys, zs, out);
    }

    fn eval_grad(&self, p: DVec3) -> (f64, DVec3) {
        eval_tape_grad(self.tape, p)
    }

    /// All at once, by the batch gradient evaluator
    /// ([`eval_grads_with_registers`]): the same values as
    /// [`eval_grad`](Field::eval_grad).
    fn eval_grads(&self, points: &[DVec3], out: &mut [DVec3]) {
        eval_tape_grads(self.tape, points, out);
    }

    /// Interval jets ([`JetEval`]) over each box: sound bounds of |grad f|.
    fn local_jets(&self, boxes: &[[DVec3; 2]], out: &mut [Jet]) -> bool {
        self.local_jets_by(None, boxes, out)
    }

    fn local_jets_by(&self, tape: Option<&Tape>, boxes: &[[DVec3; 2]], out: &mut [Jet]) -> bool {
        let box_of = |i: usize| (boxes[i][0].to_array(), boxes[i][1].to_array());
        let tape = tape.unwrap_or(self.tape);
        JET_LANES.with(|l| l.borrow_mut().eval_centred(tape, boxes.len(), box_of, out));
        true
    }

    fn local_cost(&self) -> f64 {
        JetEval::cost(self.tape)
    }

    fn grid_cost(&self, cells: u32) -> f64 {
        let (lo, hi) = self.bounds();
        f64::from(cells).powi(3) * JetEval::grid_cell_cost(self.tape, cells, lo.to_array(), hi.to_array())
    }

    /// Sound intervals over all boxes at once, op by op ([`run_lanes`]).
    fn one_signed(&self, boxes: &[[DVec3; 2]], out: &mut [bool]) {
        SIGN_LANES.with(|l| {
            let SignLanes {
                regs,
                boxes: ivs,
                values,
            } = &mut *l.borrow_mut();
            ivs.clear();
            ivs.extend(
                boxes
                    .iter()
                    .map(|[lo, hi]| [0, 1, 2].map(|a| Interval::new(lo[a], hi[a]))),
            );
            values.clear();
            values.resize(boxes.len(), <SoundInterval as TapeValue>::constant(0.0));
            run_lanes(self.tape, regs, ivs, values);
            for (o, v) in out.iter_mut().zip(values.iter()) {
                *o = v.one_signed();
            }
        });
    }

    fn prune(&self, within: Option<&Tape>, lo: DVec3, hi: DVec3) -> Option<Pruned> {
        let tape = within.unwrap_or(self.tape);
        Some(PRUNER.with(|p| p.borrow_mut().prune(tape, lo.to_array(), hi.to_array())))
    }

    fn tape_len(&self) -> Option<usize> {
        Some(self.tape.len())
    }

    fn content_key(&self) -> Option<u128> {
        let corners = [self.lo, self.hi].map(|c| c.to_array().map(f64::to_bits));
        Some(crate::tape::hash128(&(self.tape.content_hash(), corners)))
    }
}

/// The colours of `paint` as a function of the point, if a side varies.
fn color_field(paint: &Paint) -> Option<ColorField> {
    let varies = |t: &Tint| matches!(t, Tint::Field(_));
    if !varies(&paint.front) && !paint.back.as_ref().is_some_and(varies) {
        return None;
    }
    let paint = paint.clone();
    Some(ColorField(std::sync::Arc::new(
        move |points: &[DVec3], fronts: &[bool], out: &mut [Finish]| {
            for (o, c) in out.iter_mut().zip(paint_at(&paint, points, fronts)) {
                o.color = c;
            }
        },
    )))
}

/// The finish of a file with parts: each hit takes the colours and the
/// highlight of the part least there (the first on a tie; NaN counts as
/// least of nothing), and the file's where that part gives none. The
/// parts' tapes are evaluated at the hits in one batch each.
fn parts_field(parts: &[Part], file: Option<ColorField>) -> ColorField {
    let parts: std::sync::Arc<[Part]> = parts.into();
    ColorField(std::sync::Arc::new(
        move |points: &[DVec3], fronts: &[bool], out: &mut [Finish]| {
            if let Some(file) = &file {
                (file.0)(points, fronts, out);
            }
            let [xs, ys, zs] = [0, 1, 2].map(|a| points.iter().map(|p| p[a]).collect::<Vec<f64>>());
            let mut least = vec![f64::INFINITY; points.len()];
            let mut owner = vec![0; points.len()];
            let mut values = vec![0.0; points.len()];
            for (j, part) in parts.iter().enumerate() {
                BatchEval::new(&part.tape).eval(&xs, &ys, &zs, &mut values);
                for (k, &v) in values.iter().enumerate() {
                    if v < least[k] {
                        (least[k], owner[k]) = (v, j);
                    }
                }
            }
            let mut members = vec![Vec::new(); parts.len()];
            for (k, &j) in owner.iter().enumerate() {
                members[j].push(k);
            }
            for (part, mine) in parts.iter().zip(&members) {
                if let Some(s) = part.specular {
                    mine.iter().for_each(|&k| out[k].specular = s);
                }
                let Some(paint) = &part.color else { continue };
                let at: Vec<DVec3> = mine.iter().map(|&k| points[k]).collect();
                let sides: Vec<bool> = mine.iter().map(|&k| fronts[k]).collect();
                for (&k, c) in mine.iter().zip(paint_at(paint, &at, &sides)) {
                    out[k].color = c;
                }
            }
        },
    ))
}

/// The colours of `paint` at `points`, each on its front if `fronts[k]`,
/// else on its back (the front's where no back is given); each side's
/// tapes evaluated once.
fn paint_at(paint: &Paint, points: &[DVec3], fronts: &[bool]) -> Vec<DVec3> {
    let front = tint_at(&paint.front, points);
    let Some(back) = &paint.back else {
        return front;
    };
    let back = tint_at(back, points);
    front
        .into_iter()
        .zip(back)
        .zip(fronts)
        .map(|((f, b), &is_front)| if is_front { f } else { b })
        .collect()
}

/// A side's colour at each of `points`: its tapes evaluated in one batch.
fn tint_at(tint: &Tint, points: &[DVec3]) -> Vec<DVec3> {
    match tint {
        Tint::Constant(c) => vec![DVec3::from(*c); points.len()],
        Tint::Field(tapes) => {
            let [xs, ys, zs] = [0, 1, 2].map(|a| points.iter().map(|p| p[a]).collect::<Vec<f64>>());
            let channels = tapes.each_ref().map(|tape| {
                let mut v = vec![0.0; points.len()];
                BatchEval::new(tape).eval(&xs, &ys, &zs, &mut v);
                v
            });
            (0..points.len())
                .map(|k| DVec3::new(channels[0][k], channels[1][k], channels[2][k]))
                .collect()
        }
    }
}

/// The shadows and the occlusion's reach to render `surface` with: the
/// file's `shadows` and `occlusion`, where `hard`, `soft` or `occlusion`
/// (the command line's) turn them on or choose the kind; a soft spread and
/// a reach the file gives are kept, else the defaults
/// ([`Shadows::DEFAULT_SPREAD_DEG`], [`DEFAULT_OCCLUSION_REACH`] of the
/// box's diagonal).
pub fn shading_of(surface: &Surface, hard: bool, soft: bool, occlusion: bool) -> (Shadows, Option<f64>) {
    let file_spread = match surface.shadows {
        Some(ShadowSpec::Soft(spread)) => spread,
        _ => None,
    };
    let soft_shadows = Shadows::Soft {
        spread_deg: file_spread.unwrap_or(Shadows::DEFAULT_SPREAD_DEG),
    };
    let shadows = match (hard, soft, surface.shadows) {
        (_, true, _) | (false, false, Some(ShadowSpec::Soft(_))) => soft_shadows,
        (true, false, _) | (false, false, Some(ShadowSpec::Hard)) => Shadows::Hard,
        (false, false, None) => Shadows::Off,
    };
    let diagonal = DVec3::from(surface.bounds.lo).distance(DVec3::from(surface.bounds.hi));
    let reach = match (occlusion, surface.occlusion) {
        (_, Some(Some(reach))) => Some(reach),
        (true, _) | (false, Some(None)) => Some(DEFAULT_OCCLUSION_REACH * diagonal),
        (false, None) => None,
    };
    (shadows, reach.filter(|r| *r > 0.0 && r.is_finite()))
}

/// The scene a surface file describes, with defaults for what it leaves out:
/// a camera framing the surface ([`surface_framing`]), key and fill
/// lights, default colours.
pub fn scene_of(surface: &Surface, width: u32, height: u32) -> Scene {
    let lo = DVec3::from(surface.bounds.lo);
    let hi = DVec3::from(surface.bounds.hi);
    let aspect = f64::from(width.max(1)) / f64::from(height.max(1));
    let mut scene = Scene::new(surface_framing(&TapeField::new(surface), aspect));
    if let Some(c) = surface.camera {
        let target = c.target.map_or((lo + hi) * 0.5, DVec3::from);
        scene.camera = Camera::new(DVec3::from(c.eye), target, c.fov.unwrap_or(Camera::DEFAULT_FOV))
            .with_up(c.up.map(DVec3::from))
            .with_ortho(c.ortho);
    }
    scene.lights = surface
        .lights
        .iter()
        .map(|l| Light {
            position: DVec3::from(l.position),
            intensity: l.intensity,
        })
        .collect();
    if let Some(paint) = &surface.color {
        if let Some(c) = paint.front.constant() {
            scene.color = DVec3::from(c);
        }
        scene.back_color = paint.back.as_ref().and_then(Tint::constant).map(DVec3::from);
        scene.color_field = color_field(paint);
    }
    if !surface.parts.is_empty() {
        scene.color_field = Some(parts_field(&surface.parts, scene.color_field.take()));
    }
    if let Some(b) = surface.background {
        scene.background = DVec3::from(b);
    }
    scene
}
