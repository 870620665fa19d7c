//! Active regions drawn with the mouse, and their outlines on screen.

use crate::render::Rect;

/// Most regions kept; a new one beyond this replaces the oldest.
pub const MAX_REGIONS: usize = 16;
/// Colour of region outlines (0RGB).
const OUTLINE: u32 = 0x00ff_d040;
/// Colour of the rectangle being dragged.
const DRAGGING: u32 = 0x0060_c0ff;

/// The rectangle of pixels spanned by two mouse positions, clipped to a
/// `width` x `height` image; `None` when it covers no pixel or is a mere click.
pub fn rect_between(a: (f32, f32), b: (f32, f32), width: u32, height: u32) -> Option<Rect> {
    let clip = |v: f32, n: u32| {
        if v.is_finite() {
            v.floor().clamp(0.0, n as f32) as u32
        } else {
            0
        }
    };
    let (x0, x1) = (clip(a.0.min(b.0), width), clip(a.0.max(b.0), width));
    let (y0, y1) = (clip(a.1.min(b.1), height), clip(a.1.max(b.1), height));
    (x1 >= x0 + 2 && y1 >= y0 + 2).then(|| Rect::new(x0, y0, x1 - x0, y1 - y0))
}

/// The regions so far and the rectangle being dragged.
#[derive(Debug, Default)]
pub struct Regions {
    rects: Vec<Rect>,
    drag_from: Option<(f32, f32)>,
    drag_to: (f32, f32),
}

impl Regions {
    /// The finished regions.
    pub fn rects(&self) -> &[Rect] {
        &self.rects
    }

    /// Whether a drag is in progress.
    #[cfg(test)]
    pub(crate) fn dragging(&self) -> bool {
        self.drag_from.is_some()
    }

    /// Starts a drag at `at`.
    pub fn press(&mut self, at: (f32, f32)) {
        self.drag_from = Some(at);
        self.drag_to = at;
    }

    /// Moves the end of the drag.
    pub fn drag(&mut self, at: (f32, f32)) {
        self.drag_to = at;
    }

    /// Ends the drag at the last position; true when it added a region.
    pub fn release(&mut self, width: u32, height: u32) -> bool {
        let Some(from) = self.drag_from.take() else {
            return false;
        };
        let Some(r) = rect_between(from, self.drag_to, width, height) else {
            return false;
        };
        if self.rects.len() == MAX_REGIONS {
            self.rects.remove(0);
        }
        self.rects.push(r);
        true
    }

    /// Drops the regions and any drag; true when there was a region to drop.
    pub fn clear(&mut self) -> bool {
        self.drag_from = None;
        !std::mem::take(&mut self.rects).is_empty()
    }

    /// Draws the outlines of the regions and of the drag into a 0RGB buffer.
    pub fn draw(&self, buf: &mut [u32], width: u32, height: u32) {
        for r in &self.rects {
            outline(buf, width, height, r, OUTLINE);
        }
        if let Some(r) = self
            .drag_from
            .and_then(|f| rect_between(f, self.drag_to, width, height))
        {
            outline(buf, width, height, &r, DRAGGING);
        }
    }
}

/// A one-pixel outline just inside `r`, clipped to the buffer.
fn outline(buf: &mut [u32], width: u32, height: u32, r: &Rect, colour: u32) {
    let (w, h) = (width as usize, height as usize);
    if buf.len() < w * h || r.w == 0 || r.h == 0 {
        return;
    }
    let x0 = (r.x as usize).min(w);
    let y0 = (r.y as usize).min(h);
    let x1 = (r.x as usize + r.w as usize).min(w);
    let y1 = (r.y as usize + r.h as usize).min(h);
    if x0 >= x1 || y0 >= y1 {
        return;
    }
    for y in [y0, y1 - 1] {
        buf[y * w + x0..y * w + x1].fill(colour);
    }
    for y in y0..y1 {
        buf[y * w + x0] = colour;
        buf[y * w + x1 - 1] = colour;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drags_become_clipped_rectangles() {
        assert_eq!(
            rect_between((10.2, 5.0), (2.0, 20.9), 100, 100),
            Some(Rect::new(2, 5, 8, 15))
        );
        assert_eq!(
            rect_between((-5.0, -5.0), (500.0, 50.0), 64, 48),
            Some(Rect::new(0, 0, 64, 48))
        );
        assert_eq!(
            rect_between((3.0, 3.0), (3.5, 40.0), 64, 48),
            None,
            "a click or a sliver"
        );
        assert_eq!(rect_between((f32::NAN, 0.0), (10.0, 10.0), 64, 48), None, "no width");
    }

    #[test]
    fn regions_add_cap_and_clear() {
        let mut r = Regions::default();
        assert!(!r.release(64, 48), "no drag");
        r.press((1.0, 1.0));
        r.drag((20.0, 10.0));
        assert!(r.dragging() && r.release(64, 48) && !r.dragging());
        assert_eq!(r.rects(), &[Rect::new(1, 1, 19, 9)]);
        for i in 0..MAX_REGIONS {
            r.press((0.0, 0.0));
            r.drag((5.0 + i as f32, 5.0));
            r.release(64, 48);
        }
        assert_eq!(r.rects().len(), MAX_REGIONS);
        assert!(r.clear() && r.rects().is_empty() && !r.clear());
    }

    #[test]
    fn outlines_stay_inside_the_buffer() {
        let mut r = Regions::default();
        r.press((-10.0, -10.0));
        r.drag((100.0, 100.0));
        r.release(8, 6);
        r.press((2.0, 2.0));
        r.drag((5.0, 5.0));
        let mut buf = vec![0u32; 8 * 6];
        r.draw(&mut buf, 8, 6);
        assert_eq!(buf[0], OUTLINE);
        assert_eq!(buf[8 * 6 - 1], OUTLINE);
        assert_eq!(buf[2 * 8 + 2], DRAGGING);
        assert_eq!(buf[3 * 8 + 3], 0, "the inside is untouched");
        r.draw(&mut [0u32; 3], 8, 6);
    }
}
