//! Kernels chosen at run time for the CPU they run on.
//!
//! The traversal loops are written once, generic over an [`Isa`] that supplies the hot
//! 8-wide operations (child box tests, frustum test, 8-lane triangle test). [`Sse2`] is the
//! portable baseline (`wide`'s 4-lane code, two halves per 8 lanes); [`Avx2`] does the same
//! operations with 256-bit AVX registers; [`Avx512`] runs the same loops compiled for
//! AVX-512 (32 vector registers, compares into mask registers). The [`dispatch!`] macro runs a
//! public query's generic body inside a `#[target_feature]` function of the structure's
//! [`Kernel`] (the CPU's best, detected once per process), so the whole loop is compiled for
//! that instruction set, its scalar part included: the AVX2 and AVX-512 functions also enable
//! POPCNT, BMI1/2 and LZCNT (every AVX2 CPU has them), without which a lane count compiled to
//! a 17-instruction software popcount and a highest-first slot loop to a bit reversal.
//!
//! Bit-identity: every kernel performs the same IEEE f32 operations in the same order and
//! uses no fused multiply-add (FMA is enabled for the code generator only; Rust never
//! contracts `a * b + c` on its own), and SSE, AVX and AVX-512 `min`/`max`/compare
//! instructions agree lane by lane, NaN included. So every path gives the same hits, `t` and
//! primitive ids.

use std::cell::Cell;
use std::sync::OnceLock;

use wide::{f32x4, f32x8};

use super::node::{CULL_MARGIN, Frustum, Node, NodeRay, NodeRay8, WIDTH, child_key, flat};
use super::traverse::lane_mask;
use super::triangle::{WoopRay8, woop8};

/// A set of traversal kernels. [`Kernel::detected`] is the fastest the CPU supports.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Kernel {
    /// Portable baseline: SSE2 (4 lanes, 8-wide work in two halves).
    Sse2,
    /// AVX2 (+FMA enabled for code generation, fused operations not used; POPCNT, BMI1/2,
    /// LZCNT for the scalar bit loops): 8 lanes.
    Avx2,
    /// AVX-512 F/VL/DQ/BW (+AVX2, FMA and the scalar bit instructions of `Avx2`): the AVX2
    /// operations in loops compiled for AVX-512.
    Avx512,
}

impl Kernel {
    /// Every kernel, baseline first.
    pub const ALL: [Kernel; 3] = [Kernel::Sse2, Kernel::Avx2, Kernel::Avx512];

    /// The fastest kernel this CPU runs (detected on first use, then cached).
    pub fn detected() -> Kernel {
        static DETECTED: OnceLock<Kernel> = OnceLock::new();
        *DETECTED.get_or_init(|| {
            // AVX-512 pays on Zen 4 (see `Avx512`)
            if Kernel::Avx512.is_supported() {
                Kernel::Avx512
            } else if Kernel::Avx2.is_supported() {
                Kernel::Avx2
            } else {
                Kernel::Sse2
            }
        })
    }

    /// Whether this CPU can run the kernel.
    pub fn is_supported(self) -> bool {
        match self {
            Kernel::Sse2 => true,
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2 => {
                std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
                    // the scalar bit loops (child masks, lane counts): every AVX2 CPU has these
                    && std::arch::is_x86_feature_detected!("popcnt")
                    && std::arch::is_x86_feature_detected!("bmi1")
                    && std::arch::is_x86_feature_detected!("bmi2")
                    && std::arch::is_x86_feature_detected!("lzcnt")
            }
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx512 => {
                Kernel::Avx2.is_supported()
                    && std::arch::is_x86_feature_detected!("avx512f")
                    && std::arch::is_x86_feature_detected!("avx512vl")
                    && std::arch::is_x86_feature_detected!("avx512dq")
                    && std::arch::is_x86_feature_detected!("avx512bw")
            }
            #[cfg(not(target_arch = "x86_64"))]
            Kernel::Avx2 | Kernel::Avx512 => false,
        }
    }

    /// The kernels this CPU runs, baseline first.
    pub fn supported() -> Vec<Kernel> {
        Kernel::ALL
            .into_iter()
            .filter(|k| k.is_supported())
            .collect()
    }

    /// Lower-case name (`sse2`, `avx2`, `avx512`).
    pub fn name(self) -> &'static str {
        match self {
            Kernel::Sse2 => "sse2",
            Kernel::Avx2 => "avx2",
            Kernel::Avx512 => "avx512",
        }
    }

    /// The kernel of a name given by [`Kernel::name`].
    pub fn from_name(name: &str) -> Option<Kernel> {
        Kernel::ALL.into_iter().find(|k| k.name() == name)
    }
}

/// The `kernel` and `set_kernel` methods of a structure that has a `kernel: Kernel`
/// field and dispatches its queries on it ([`super::TriangleBvh`], [`super::Bvh`]).
macro_rules! kernel_accessors {
    () => {
        /// The kernels the queries run on ([`Kernel::detected`] after the build).
        pub fn kernel(&self) -> Kernel {
            self.kernel
        }

        /// Runs the queries on `kernel` (every kernel gives bit-identical results).
        /// Returns `false` and keeps the current one when this CPU cannot run `kernel`.
        pub fn set_kernel(&mut self, kernel: Kernel) -> bool {
            let ok = kernel.is_supported();
            if ok {
                self.kernel = kernel;
            }
            ok
        }
    };
}
pub(crate) use kernel_accessors;

/// Runs `f` compiled for AVX2 (it is inlined: `f` is an `#[inline(always)]` closure).
///
/// # Safety
/// The CPU must support [`Kernel::Avx2`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma,popcnt,bmi1,bmi2,lzcnt")]
pub(crate) unsafe fn run_avx2<R>(f: impl FnOnce() -> R) -> R {
    f()
}

/// Runs `f` compiled for AVX-512 (as [`run_avx2`]).
///
/// # Safety
/// The CPU must support [`Kernel::Avx512`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl,avx512dq,avx512bw,avx2,fma,popcnt,bmi1,bmi2,lzcnt")]
pub(crate) unsafe fn run_avx512<R>(f: impl FnOnce() -> R) -> R {
    f()
}

/// [`Isa::outlined`] of the baseline kernels: `f` in a function of its own.
#[inline(never)]
fn outlined_plain<R>(f: impl FnOnce() -> R) -> R {
    f()
}

/// [`Isa::outlined`] of [`Avx2`]: `f` in a function of its own compiled for AVX2.
///
/// # Safety
/// The CPU must support [`Kernel::Avx2`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma,popcnt,bmi1,bmi2,lzcnt")]
#[inline(never)]
unsafe fn outlined_avx2<R>(f: impl FnOnce() -> R) -> R {
    f()
}

/// [`Isa::outlined`] of [`Avx512`] (as [`outlined_avx2`]).
///
/// # Safety
/// The CPU must support [`Kernel::Avx512`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl,avx512dq,avx512bw,avx2,fma,popcnt,bmi1,bmi2,lzcnt")]
#[inline(never)]
unsafe fn outlined_avx512<R>(f: impl FnOnce() -> R) -> R {
    f()
}

/// 8 f32 lanes for the per-packet setup ([`Isa::V8`]). Every implementation performs the
/// same IEEE operations (`min`/`max` are SSE's `minps`/`maxps`: the second operand when
/// either is NaN), and compares give lane bit masks (bit `l` = lane `l`).
pub(crate) trait Vec8:
    Copy
    + std::ops::Add<Output = Self>
    + std::ops::Sub<Output = Self>
    + std::ops::Mul<Output = Self>
    + std::ops::Div<Output = Self>
{
    fn splat(x: f32) -> Self;
    fn load(a: &[f32; 8]) -> Self;
    fn store(self) -> [f32; 8];
    /// As `wide::f32x8` (for the structures that keep lanes).
    #[inline(always)]
    fn wide(self) -> f32x8 {
        f32x8::from(self.store())
    }
    fn abs(self) -> Self;
    /// [`cull_of`](super::node::cull_of) of each lane (same operations).
    #[inline(always)]
    fn cull_of(self) -> Self {
        self + self.abs() * Self::splat(CULL_MARGIN)
    }
    fn eq(self, o: Self) -> u32;
    fn ge(self, o: Self) -> u32;
    fn gt(self, o: Self) -> u32;
    fn lt(self, o: Self) -> u32;
    /// Lanes neither infinite nor NaN.
    fn finite(self) -> u32;
    /// Lanes with the sign bit set (`-0.0` included).
    fn sign_bits(self) -> u32;
    /// The lanes of `bits` from `self`, the others from `o`.
    fn select(self, o: Self, bits: u32) -> Self;
    /// Horizontal minimum: the two halves, then [`reduce4`]'s two shuffled steps.
    fn hmin(self) -> f32;
    /// Horizontal maximum (as [`Vec8::hmin`]).
    fn hmax(self) -> f32;
}

impl Vec8 for f32x8 {
    #[inline(always)]
    fn splat(x: f32) -> Self {
        f32x8::splat(x)
    }
    #[inline(always)]
    fn load(a: &[f32; 8]) -> Self {
        f32x8::from(*a)
    }
    #[inline(always)]
    fn store(self) -> [f32; 8] {
        self.to_array()
    }
    #[inline(always)]
    fn wide(self) -> f32x8 {
        self
    }
    #[inline(always)]
    fn abs(self) -> Self {
        f32x8::abs(self)
    }
    #[inline(always)]
    fn eq(self, o: Self) -> u32 {
        self.simd_eq(o).to_bitmask()
    }
    #[inline(always)]
    fn ge(self, o: Self) -> u32 {
        self.simd_ge(o).to_bitmask()
    }
    #[inline(always)]
    fn gt(self, o: Self) -> u32 {
        self.simd_gt(o).to_bitmask()
    }
    #[inline(always)]
    fn lt(self, o: Self) -> u32 {
        self.simd_lt(o).to_bitmask()
    }
    #[inline(always)]
    fn finite(self) -> u32 {
        self.is_finite().to_bitmask()
    }
    #[inline(always)]
    fn sign_bits(self) -> u32 {
        self.to_bitmask()
    }
    #[inline(always)]
    fn select(self, o: Self, bits: u32) -> Self {
        lane_mask(bits).select(self, o)
    }
    #[inline(always)]
    fn hmin(self) -> f32 {
        let a = self.to_array();
        let m =
            f32x4::from([a[0], a[1], a[2], a[3]]).fast_min(f32x4::from([a[4], a[5], a[6], a[7]]));
        reduce4(m, |x, y| x.fast_min(y))
    }
    #[inline(always)]
    fn hmax(self) -> f32 {
        let a = self.to_array();
        let m =
            f32x4::from([a[0], a[1], a[2], a[3]]).fast_max(f32x4::from([a[4], a[5], a[6], a[7]]));
        reduce4(m, |x, y| x.fast_max(y))
    }
}

/// `op` over the 4 lanes of `m` in two shuffled steps (SSE shuffles in registers; the
/// array round trip of the portable form cost ~15 instructions per reduction).
#[inline(always)]
pub(crate) fn reduce4(m: f32x4, op: impl Fn(f32x4, f32x4) -> f32x4) -> f32 {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{__m128, _mm_movehl_ps, _mm_shuffle_ps};
        let v: __m128 = m.into();
        // SAFETY: SSE is part of the x86_64 baseline.
        let hi = f32x4::from(unsafe { _mm_movehl_ps(v, v) });
        let m2: __m128 = op(m, hi).into();
        let odd = f32x4::from(unsafe { _mm_shuffle_ps::<0b01>(m2, m2) });
        op(f32x4::from(m2), odd).as_array()[0]
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let a = m.to_array();
        let x = op(f32x4::splat(a[0]), f32x4::splat(a[1]));
        let y = op(f32x4::splat(a[2]), f32x4::splat(a[3]));
        op(x, y).as_array()[0]
    }
}

/// `dispatch!(kernel, I => body)`: evaluates `body` (generic over the [`Isa`] named `I`) with
/// the kernels of `kernel`, compiled for its instruction set. `kernel` must be supported by
/// this CPU (a structure's kernel only ever is, see `set_kernel`).
macro_rules! dispatch {
    ($kernel:expr, $I:ident => $body:expr) => {
        match $kernel {
            #[cfg(target_arch = "x86_64")]
            $crate::accel::isa::Kernel::Avx512 => {
                type $I = $crate::accel::isa::Avx512;
                // SAFETY: the kernel is supported (see the macro's comment).
                unsafe {
                    $crate::accel::isa::run_avx512(
                        #[inline(always)]
                        || $body,
                    )
                }
            }
            #[cfg(target_arch = "x86_64")]
            $crate::accel::isa::Kernel::Avx2 => {
                type $I = $crate::accel::isa::Avx2;
                // SAFETY: as above.
                unsafe {
                    $crate::accel::isa::run_avx2(
                        #[inline(always)]
                        || $body,
                    )
                }
            }
            _ => {
                type $I = $crate::accel::isa::Sse2;
                $body
            }
        }
    };
}
pub(crate) use dispatch;

/// The hot 8-wide operations of the traversal loops.
pub(crate) trait Isa {
    /// 8 f32 lanes in this instruction set's registers (one 256-bit register for AVX2 and
    /// AVX-512, two SSE halves for the baseline), for the per-packet setup.
    type V8: Vec8;
    /// Runs `f` in a function of its own, compiled for this instruction set: for rarely
    /// taken work inside a hot loop (the per-lane fall-back of the packet traversal), which
    /// inlined would enlarge the loop's stack frame and spill its registers.
    fn outlined<R>(f: impl FnOnce() -> R) -> R;
    /// Single ray against the (up to 8) child boxes of `n` over `[t_min, cull]`, near/far
    /// planes fixed for octant `OCT`: the hit mask; the entry distances go to `tn` (the
    /// caller's, kept across its loop, so that the 32-byte store lands in aligned memory).
    fn node_hit<const OCT: u32>(nr: &NodeRay, n: &Node, cull: f32, tn: &mut ChildLanes<f32>)
    -> u32;
    /// [`Isa::node_hit`] for the first node of an any-hit query (the root), whose interior
    /// children it visits longest stretch of the ray inside first: the hit mask and per child `child_key(tn - tf, slot)` (entry
    /// minus exit distance, the exit clamped to `cull`), computed in vector lanes, written to
    /// `keys` (as `tn` of [`Isa::node_hit`]).
    fn node_hit_keys<const OCT: u32>(
        nr: &NodeRay,
        n: &Node,
        cull: f32,
        keys: &mut ChildLanes<u32>,
    ) -> u32;
    /// A packet's frustum against the child boxes (see [`Frustum::hit`]).
    /// `OCT` must equal `fr.oct`.
    fn frustum_hit<const OCT: u32>(fr: &Frustum, n: &Node, cull: f32) -> (u32, [f32; WIDTH]);
    /// [`Isa::frustum_hit`], also returning the exit distances' upper bounds.
    fn frustum_hit_span<const OCT: u32>(fr: &Frustum, n: &Node, cull: f32) -> (u32, Span);
    /// 8 rays against child `i` of `n` (see [`NodeRay8::hit1`]): the lane mask.
    fn lanes_hit(r8: &NodeRay8, n: &Node, i: usize, cull: f32x8) -> u32;
    /// 8-lane triangle test (see [`woop8`]), `t`, `v`, `w`, `det` in the lanes [`Isa::V8`].
    fn woop8(r: &WoopRay8, rel: &[f32x4; 9], j: usize) -> Woop8<Self::V8>;
    /// Whether the packet leaf tests go two slots at a time ([`Isa::woop8_pair`]): only where
    /// that is one test (AVX-512); two 8-lane tests in one call measured 7.8 % more
    /// instructions than one per slot (AVX2, Sponza packet8).
    const PAIRED_WOOP8: bool = false;
    /// Slots `2p` and `2p + 1` of a block against the 8 rays: [`Isa::woop8`] of both, the hit
    /// masks in one (bits 0-7 slot `2p`, bits 8-15 slot `2p + 1`). The default makes the two
    /// 8-lane tests one after the other; [`Avx512`] makes both in one 16-lane test (same
    /// operations per lane, so the same bits).
    #[inline(always)]
    fn woop8_pair(r: &WoopRay8, rel: &[f32x4; 9], p: usize) -> WoopPair<Self::V8> {
        let (m0, t0, v0, w0, d0) = Self::woop8(r, rel, 2 * p);
        let (m1, t1, v1, w1, d1) = Self::woop8(r, rel, 2 * p + 1);
        (m0 | m1 << 8, [(t0, v0, w0, d0), (t1, v1, w1, d1)])
    }
}

/// [`Isa::woop8_pair`]'s hit masks (slot `2p` in bits 0-7, slot `2p + 1` in bits 8-15) and
/// `t`, `v`, `w`, `det` of each slot.
pub(crate) type WoopPair<V> = (u32, [(V, V, V, V); 2]);

/// One value per child of a node, 32-byte aligned: the box tests store their vector
/// results here and the traversal reads them back per child. Aligned, the 32-byte store can
/// never be split across cache lines or pages (a split store makes the reads wait for it).
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(32))]
pub(crate) struct ChildLanes<T>(pub [T; WIDTH]);

// the AVX2 box tests write a whole 8-lane register into `ChildLanes` with one store
const _: () = assert!(WIDTH == 8 && size_of::<ChildLanes<u32>>() == 32);

impl<T> std::ops::Deref for ChildLanes<T> {
    type Target = [T; WIDTH];
    #[inline(always)]
    fn deref(&self) -> &[T; WIDTH] {
        &self.0
    }
}

/// The 8-lane triangle test's hit mask and `t`, `v`, `w`, `det` per lane.
pub(crate) type Woop8<V> = (u32, V, V, V, V);

/// Entry and exit distances of a node's children.
pub(crate) type Span = ([f32; WIDTH], [f32; WIDTH]);

/// The portable kernels.
pub(crate) struct Sse2;

impl Isa for Sse2 {
    type V8 = f32x8;
    #[inline(always)]
    fn outlined<R>(f: impl FnOnce() -> R) -> R {
        outlined_plain(f)
    }
    #[inline(always)]
    fn node_hit<const OCT: u32>(
        nr: &NodeRay,
        n: &Node,
        cull: f32,
        tn: &mut ChildLanes<f32>,
    ) -> u32 {
        let (mask, t) = nr.hit_oct::<OCT>(n, cull);
        *tn = ChildLanes(flat(t));
        mask
    }
    #[inline(always)]
    fn node_hit_keys<const OCT: u32>(
        nr: &NodeRay,
        n: &Node,
        cull: f32,
        keys: &mut ChildLanes<u32>,
    ) -> u32 {
        let (mask, t, f) = nr.hit_oct_span::<OCT>(n, cull);
        let (t, f) = (flat(t), flat(f));
        *keys = ChildLanes(std::array::from_fn(|i| child_key(t[i] - f[i], i)));
        mask
    }
    #[inline(always)]
    fn frustum_hit<const OCT: u32>(fr: &Frustum, n: &Node, cull: f32) -> (u32, [f32; WIDTH]) {
        let (mask, t) = fr.hit::<OCT>(n, cull);
        (mask, flat(t))
    }
    #[inline(always)]
    fn frustum_hit_span<const OCT: u32>(fr: &Frustum, n: &Node, cull: f32) -> (u32, Span) {
        let (mask, t, f) = fr.hit_span::<OCT>(n, cull);
        (mask, (flat(t), flat(f)))
    }
    #[inline(always)]
    fn lanes_hit(r8: &NodeRay8, n: &Node, i: usize, cull: f32x8) -> u32 {
        r8.hit1(n, i, cull).0
    }
    #[inline(always)]
    fn woop8(r: &WoopRay8, rel: &[f32x4; 9], j: usize) -> Woop8<f32x8> {
        woop8(r, rel, j)
    }
}

thread_local! {
    /// Node box tests made by [`Counting`] on this thread.
    static NODE_TESTS: Cell<u64> = const { Cell::new(0) };
}

/// The portable kernels, counting node tests (for [`super::TriangleBvh::visits`]).
pub(crate) struct Counting;

impl Counting {
    /// Node tests counted on this thread since the last call.
    pub fn take() -> u64 {
        NODE_TESTS.with(|c| c.replace(0))
    }
    #[inline(always)]
    fn count() {
        NODE_TESTS.with(|c| c.set(c.get() + 1));
    }
}

impl Isa for Counting {
    type V8 = f32x8;
    #[inline(always)]
    fn outlined<R>(f: impl FnOnce() -> R) -> R {
        outlined_plain(f)
    }
    #[inline(always)]
    fn node_hit<const OCT: u32>(
        nr: &NodeRay,
        n: &Node,
        cull: f32,
        tn: &mut ChildLanes<f32>,
    ) -> u32 {
        Self::count();
        Sse2::node_hit::<OCT>(nr, n, cull, tn)
    }
    #[inline(always)]
    fn node_hit_keys<const OCT: u32>(
        nr: &NodeRay,
        n: &Node,
        cull: f32,
        keys: &mut ChildLanes<u32>,
    ) -> u32 {
        Self::count();
        Sse2::node_hit_keys::<OCT>(nr, n, cull, keys)
    }
    #[inline(always)]
    fn frustum_hit<const OCT: u32>(fr: &Frustum, n: &Node, cull: f32) -> (u32, [f32; WIDTH]) {
        Self::count();
        Sse2::frustum_hit::<OCT>(fr, n, cull)
    }
    #[inline(always)]
    fn frustum_hit_span<const OCT: u32>(fr: &Frustum, n: &Node, cull: f32) -> (u32, Span) {
        Self::count();
        Sse2::frustum_hit_span::<OCT>(fr, n, cull)
    }
    #[inline(always)]
    fn lanes_hit(r8: &NodeRay8, n: &Node, i: usize, cull: f32x8) -> u32 {
        Sse2::lanes_hit(r8, n, i, cull)
    }
    #[inline(always)]
    fn woop8(r: &WoopRay8, rel: &[f32x4; 9], j: usize) -> Woop8<f32x8> {
        Sse2::woop8(r, rel, j)
    }
}

/// The AVX2 kernels. Only ever instantiated inside `#[target_feature(enable = "avx2,fma")]`
/// functions, which are only called when [`Kernel::Avx2`] is supported.
#[cfg(target_arch = "x86_64")]
pub(crate) struct Avx2;

#[cfg(target_arch = "x86_64")]
impl Isa for Avx2 {
    type V8 = avx2::M256;
    #[inline(always)]
    fn outlined<R>(f: impl FnOnce() -> R) -> R {
        // SAFETY: see the type's comment (AVX2 is present whenever this runs).
        unsafe { outlined_avx2(f) }
    }
    #[inline(always)]
    fn node_hit<const OCT: u32>(
        nr: &NodeRay,
        n: &Node,
        cull: f32,
        tn: &mut ChildLanes<f32>,
    ) -> u32 {
        // SAFETY: see the type's comment (AVX2 is present whenever this runs).
        unsafe { avx2::node_hit::<OCT>(nr, n, cull, tn) }
    }
    #[inline(always)]
    fn node_hit_keys<const OCT: u32>(
        nr: &NodeRay,
        n: &Node,
        cull: f32,
        keys: &mut ChildLanes<u32>,
    ) -> u32 {
        // SAFETY: as above.
        unsafe { avx2::node_hit_keys::<OCT>(nr, n, cull, keys) }
    }
    #[inline(always)]
    fn frustum_hit<const OCT: u32>(fr: &Frustum, n: &Node, cull: f32) -> (u32, [f32; WIDTH]) {
        // SAFETY: as above.
        unsafe { avx2::frustum_hit::<OCT>(fr, n, cull) }
    }
    #[inline(always)]
    fn frustum_hit_span<const OCT: u32>(fr: &Frustum, n: &Node, cull: f32) -> (u32, Span) {
        // SAFETY: as above.
        unsafe { avx2::frustum_hit_span::<OCT>(fr, n, cull) }
    }
    #[inline(always)]
    fn lanes_hit(r8: &NodeRay8, n: &Node, i: usize, cull: f32x8) -> u32 {
        // SAFETY: as above.
        unsafe { avx2::lanes_hit(r8, n, i, cull) }
    }
    #[inline(always)]
    fn woop8(r: &WoopRay8, rel: &[f32x4; 9], j: usize) -> Woop8<avx2::M256> {
        // SAFETY: as above.
        unsafe { avx2::woop8(r, rel, j) }
    }
}

/// The AVX-512 kernels. Only ever instantiated inside `#[target_feature(enable =
/// "avx512f,avx512vl,avx512dq,avx512bw,avx2,fma")]` functions ([`run_avx512`]), which are only
/// called when [`Kernel::Avx512`] is supported.
///
/// The box tests are the AVX2 ones. Measured on Zen 4 (2 threads, `feny bench` rays per
/// CPU-second against `--kernel avx2`, alternated, machine under load): a 512-bit single-ray
/// test (near and negated far slabs of all 8 children in one register, one `max` chain) made
/// single rays 15-25 % slower than the AVX2 test in the same loop (the lane insert and extract
/// lengthen the node-to-node dependency chain); a 512-bit frustum test measured the same as
/// AVX2; ordering the children branch-free by rank (64-bit (key, slot) compares) was slower
/// than the insertion sort of the 2-4 children hit. What pays is compiling the loops for
/// AVX-512 (32 vector registers, mask compares): on the nine meshes of
/// `benches/compare-embree.sh`, +3-21 % for single rays, +4-36 % for occlusion rays, -3 to +9 %
/// (noise) for packets.
#[cfg(target_arch = "x86_64")]
pub(crate) struct Avx512;

#[cfg(target_arch = "x86_64")]
impl Isa for Avx512 {
    // AVX-512 compiles the AVX2 lanes' compares into mask registers itself
    type V8 = avx2::M256;
    const PAIRED_WOOP8: bool = true;
    #[inline(always)]
    fn outlined<R>(f: impl FnOnce() -> R) -> R {
        // SAFETY: see the type's comment (AVX-512 is present whenever this runs).
        unsafe { outlined_avx512(f) }
    }
    // the box tests are the AVX2 ones (see the type's comment)
    #[inline(always)]
    fn node_hit<const OCT: u32>(
        nr: &NodeRay,
        n: &Node,
        cull: f32,
        tn: &mut ChildLanes<f32>,
    ) -> u32 {
        Avx2::node_hit::<OCT>(nr, n, cull, tn)
    }
    #[inline(always)]
    fn node_hit_keys<const OCT: u32>(
        nr: &NodeRay,
        n: &Node,
        cull: f32,
        keys: &mut ChildLanes<u32>,
    ) -> u32 {
        Avx2::node_hit_keys::<OCT>(nr, n, cull, keys)
    }
    #[inline(always)]
    fn frustum_hit<const OCT: u32>(fr: &Frustum, n: &Node, cull: f32) -> (u32, [f32; WIDTH]) {
        Avx2::frustum_hit::<OCT>(fr, n, cull)
    }
    #[inline(always)]
    fn frustum_hit_span<const OCT: u32>(fr: &Frustum, n: &Node, cull: f32) -> (u32, Span) {
        Avx2::frustum_hit_span::<OCT>(fr, n, cull)
    }
    #[inline(always)]
    fn lanes_hit(r8: &NodeRay8, n: &Node, i: usize, cull: f32x8) -> u32 {
        // SAFETY: see the type's comment (AVX-512 is present whenever this runs).
        unsafe { avx512::lanes_hit(r8, n, i, cull) }
    }
    #[inline(always)]
    fn woop8(r: &WoopRay8, rel: &[f32x4; 9], j: usize) -> Woop8<avx2::M256> {
        // SAFETY: as above.
        unsafe { avx512::woop8(r, rel, j) }
    }
    #[inline(always)]
    fn woop8_pair(r: &WoopRay8, rel: &[f32x4; 9], p: usize) -> WoopPair<avx2::M256> {
        // SAFETY: as above.
        unsafe { avx512::woop8_pair(r, rel, p) }
    }
}

/// `std::ops::$tr` for the AVX lane wrapper `$ty` (8 or 16 lanes, of the `avx2` and `avx512`
/// modules below) from the intrinsic `$f`. Each wrapper's comment says why its `unsafe` is sound.
#[cfg(target_arch = "x86_64")]
macro_rules! lane_op {
    ($ty:ident, $tr:ident, $m:ident, $f:ident) => {
        impl std::ops::$tr for $ty {
            type Output = $ty;
            #[inline(always)]
            fn $m(self, o: $ty) -> $ty {
                // SAFETY: see the type's comment.
                $ty(unsafe { $f(self.0, o.0) })
            }
        }
    };
}

/// AVX versions of the kernels of `node.rs` and `triangle.rs`, operation for operation
/// (same order, same operands: `max(a, b)` here is `a.fast_max(b)` there).
#[cfg(target_arch = "x86_64")]
mod avx2 {
    use std::arch::x86_64::*;

    use wide::{f32x4, f32x8};

    use super::super::node::{
        FAR_SCALE, Frustum, Node, NodeRay, NodeRay8, WIDTH, far_plane, near_plane,
    };
    use super::super::triangle::{Lanes, WoopRay8, woop_lanes};
    use super::Span;

    /// Loads 8 floats (any alignment).
    #[inline(always)]
    pub(super) unsafe fn ld(v: &[f32; 8]) -> __m256 {
        unsafe { _mm256_loadu_ps(v.as_ptr()) }
    }

    /// Broadcasts lane 0 of a splat `f32x4`.
    #[inline(always)]
    unsafe fn splat_of(v: &f32x4) -> __m256 {
        unsafe { _mm256_broadcast_ss(&v.as_array()[0]) }
    }

    /// Plane `k` of the node's 8 child boxes.
    #[inline(always)]
    unsafe fn plane(n: &Node, k: usize) -> __m256 {
        // `[f32x4; 2]` is 8 consecutive floats
        unsafe { _mm256_loadu_ps(n.planes[k].as_ptr() as *const f32) }
    }

    #[inline(always)]
    pub(super) unsafe fn store(v: __m256) -> [f32; 8] {
        let mut out = [0f32; 8];
        unsafe { _mm256_storeu_ps(out.as_mut_ptr(), v) };
        out
    }

    // `target_feature` (not `inline(always)`): inlined into the AVX2 queries, and a
    // single call where a closure of theirs (compiled without AVX) uses it
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    pub unsafe fn node_hit<const OCT: u32>(
        nr: &NodeRay,
        n: &Node,
        cull: f32,
        tn: &mut super::ChildLanes<f32>,
    ) -> u32 {
        let (mask, tnear, _) = unsafe { node_span::<OCT>(nr, n, cull) };
        // SAFETY: `ChildLanes` is 32-byte aligned and holds 8 floats.
        unsafe { _mm256_store_ps(tn.0.as_mut_ptr(), tnear) };
        mask
    }

    // `target_feature` (not `inline(always)`): as above
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    pub unsafe fn node_hit_keys<const OCT: u32>(
        nr: &NodeRay,
        n: &Node,
        cull: f32,
        keys: &mut super::ChildLanes<u32>,
    ) -> u32 {
        unsafe {
            let (mask, tnear, tfar) = node_span::<OCT>(nr, n, cull);
            // `child_key` in the lanes: ordered bits of `tn - tf`, low 3 bits the slot
            let b = _mm256_castps_si256(_mm256_sub_ps(tnear, tfar));
            let flip = _mm256_or_si256(_mm256_srai_epi32::<31>(b), _mm256_set1_epi32(i32::MIN));
            let key = _mm256_or_si256(
                _mm256_and_si256(_mm256_xor_si256(b, flip), _mm256_set1_epi32(!7)),
                _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7),
            );
            // `ChildLanes` is 32-byte aligned and holds 8 u32
            _mm256_store_si256(keys.0.as_mut_ptr() as *mut __m256i, key);
            mask
        }
    }

    /// The hit mask, entry and exit distances of the 8 children, in registers.
    #[inline(always)]
    unsafe fn node_span<const OCT: u32>(
        nr: &NodeRay,
        n: &Node,
        cull: f32,
    ) -> (u32, __m256, __m256) {
        let near = |a| near_plane(OCT, a);
        let far = |a| far_plane(OCT, a);
        unsafe {
            let (ox, oy, oz) = (splat_of(&nr.o[0]), splat_of(&nr.o[1]), splat_of(&nr.o[2]));
            let t = |k: usize, o: __m256, inv: &f32x4| {
                _mm256_mul_ps(_mm256_sub_ps(plane(n, k), o), splat_of(inv))
            };
            let tx0 = t(near(0), ox, &nr.inv[0]);
            let ty0 = t(near(1), oy, &nr.inv[1]);
            let tz0 = t(near(2), oz, &nr.inv[2]);
            let tx1 = t(far(0), ox, &nr.inv_far[0]);
            let ty1 = t(far(1), oy, &nr.inv_far[1]);
            let tz1 = t(far(2), oz, &nr.inv_far[2]);
            let tnear = _mm256_max_ps(
                tx0,
                _mm256_max_ps(ty0, _mm256_max_ps(tz0, splat_of(&nr.tmin))),
            );
            let tfar = _mm256_min_ps(
                tx1,
                _mm256_min_ps(ty1, _mm256_min_ps(tz1, _mm256_set1_ps(cull))),
            );
            let mask = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OS>(tnear, tfar)) as u32;
            (mask, tnear, tfar)
        }
    }

    // `target_feature` (not `inline(always)`): inlined into the AVX2 queries, and a
    // single call where a closure of theirs (compiled without AVX) uses it
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    pub unsafe fn frustum_hit<const OCT: u32>(
        fr: &Frustum,
        n: &Node,
        cull: f32,
    ) -> (u32, [f32; WIDTH]) {
        let (mask, (tnear, _)) = unsafe { frustum_hit_span::<OCT>(fr, n, cull) };
        (mask, tnear)
    }

    // `target_feature` (not `inline(always)`): as above
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    pub unsafe fn frustum_hit_span<const OCT: u32>(
        fr: &Frustum,
        n: &Node,
        cull: f32,
    ) -> (u32, Span) {
        debug_assert_eq!(u32::from(fr.oct), OCT);
        unsafe {
            let mut tnear = _mm256_set1_ps(fr.tmin);
            let mut tfar = _mm256_set1_ps(f32::INFINITY);
            for a in 0..3 {
                let xn = _mm256_sub_ps(plane(n, near_plane(OCT, a)), _mm256_set1_ps(fr.o_near[a]));
                let xf = _mm256_sub_ps(plane(n, far_plane(OCT, a)), _mm256_set1_ps(fr.o_far[a]));
                let lo = _mm256_mul_ps(xn, _mm256_set1_ps(fr.i_near[a]));
                let hi = _mm256_mul_ps(xf, _mm256_set1_ps(fr.i_far[a]));
                tnear = _mm256_max_ps(lo, tnear);
                tfar = _mm256_min_ps(hi, tfar);
            }
            let tfar = _mm256_min_ps(
                _mm256_mul_ps(tfar, _mm256_set1_ps(FAR_SCALE)),
                _mm256_set1_ps(cull),
            );
            let mask = _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OS>(tnear, tfar)) as u32;
            (mask, (store(tnear), store(tfar)))
        }
    }

    // `target_feature` (not `inline(always)`): inlined into the AVX2 queries, and a
    // single call where a closure of theirs (compiled without AVX) uses it
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    pub unsafe fn lanes_hit(r8: &NodeRay8, n: &Node, i: usize, cull: f32x8) -> u32 {
        unsafe {
            let p = |k: usize| _mm256_set1_ps(n.plane(k, i));
            let t = |k: usize, o: &f32x8, inv: &f32x8| {
                _mm256_mul_ps(_mm256_sub_ps(p(k), ld(o.as_array())), ld(inv.as_array()))
            };
            let tx0 = t(r8.near[0], &r8.o[0], &r8.inv[0]);
            let ty0 = t(r8.near[1], &r8.o[1], &r8.inv[1]);
            let tz0 = t(r8.near[2], &r8.o[2], &r8.inv[2]);
            let tx1 = t(r8.far[0], &r8.o[0], &r8.inv_far[0]);
            let ty1 = t(r8.far[1], &r8.o[1], &r8.inv_far[1]);
            let tz1 = t(r8.far[2], &r8.o[2], &r8.inv_far[2]);
            let tnear = _mm256_max_ps(
                tx0,
                _mm256_max_ps(ty0, _mm256_max_ps(tz0, ld(r8.tmin.as_array()))),
            );
            let tfar = _mm256_min_ps(
                tx1,
                _mm256_min_ps(ty1, _mm256_min_ps(tz1, ld(cull.as_array()))),
            );
            _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OS>(tnear, tfar)) as u32
        }
    }

    /// 8 AVX lanes for the generic triangle kernel and the per-packet setup
    /// ([`super::Vec8`]). Its operations are only reached from [`woop8`] below and from the
    /// AVX2 and AVX-512 queries, which run only where AVX2 is present.
    #[derive(Clone, Copy)]
    pub struct M256(pub(super) __m256);

    lane_op!(M256, Add, add, _mm256_add_ps);
    lane_op!(M256, Sub, sub, _mm256_sub_ps);
    lane_op!(M256, Mul, mul, _mm256_mul_ps);
    lane_op!(M256, Div, div, _mm256_div_ps);
    lane_op!(M256, BitAnd, bitand, _mm256_and_ps);
    lane_op!(M256, BitOr, bitor, _mm256_or_ps);

    // SAFETY (every `unsafe` block of this impl): see the type's comment.
    impl Lanes for M256 {
        type Array = [f32; 8];
        type Mask = M256;
        #[inline(always)]
        fn zero() -> Self {
            M256(unsafe { _mm256_setzero_ps() })
        }
        #[inline(always)]
        fn to_lanes(self) -> [f32; 8] {
            unsafe { store(self.0) }
        }
        #[inline(always)]
        fn from_lanes(a: [f32; 8]) -> Self {
            M256(unsafe { ld(&a) })
        }
        #[inline(always)]
        fn eq(self, o: Self) -> Self {
            M256(unsafe { _mm256_cmp_ps::<_CMP_EQ_OQ>(self.0, o.0) })
        }
        #[inline(always)]
        fn ge(self, o: Self) -> Self {
            M256(unsafe { _mm256_cmp_ps::<_CMP_GE_OS>(self.0, o.0) })
        }
        #[inline(always)]
        fn le(self, o: Self) -> Self {
            M256(unsafe { _mm256_cmp_ps::<_CMP_LE_OS>(self.0, o.0) })
        }
        #[inline(always)]
        fn min(self, o: Self) -> Self {
            M256(unsafe { _mm256_min_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn max(self, o: Self) -> Self {
            M256(unsafe { _mm256_max_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn and_not(a: Self, b: Self) -> Self {
            M256(unsafe { _mm256_andnot_ps(b.0, a.0) })
        }
        #[inline(always)]
        fn bits(m: Self) -> u32 {
            unsafe { _mm256_movemask_ps(m.0) as u32 }
        }
    }

    impl M256 {
        #[inline(always)]
        fn cmp_bits<const P: i32>(self, o: Self) -> u32 {
            // SAFETY: see the type's comment.
            unsafe { _mm256_movemask_ps(_mm256_cmp_ps::<P>(self.0, o.0)) as u32 }
        }
        /// `op` over the two 128-bit halves, then [`super::reduce4`]'s steps.
        #[inline(always)]
        fn reduce(self, op: impl Fn(__m128, __m128) -> __m128) -> f32 {
            // SAFETY: see the type's comment.
            unsafe {
                let m = op(
                    _mm256_castps256_ps128(self.0),
                    _mm256_extractf128_ps::<1>(self.0),
                );
                let m2 = op(m, _mm_movehl_ps(m, m));
                _mm_cvtss_f32(op(m2, _mm_shuffle_ps::<0b01>(m2, m2)))
            }
        }
    }

    // SAFETY (every `unsafe` block of this impl): see the type's comment.
    impl super::Vec8 for M256 {
        #[inline(always)]
        fn splat(x: f32) -> Self {
            M256(unsafe { _mm256_set1_ps(x) })
        }
        #[inline(always)]
        fn load(a: &[f32; 8]) -> Self {
            M256(unsafe { ld(a) })
        }
        #[inline(always)]
        fn store(self) -> [f32; 8] {
            unsafe { store(self.0) }
        }
        #[inline(always)]
        fn abs(self) -> Self {
            M256(unsafe { _mm256_andnot_ps(_mm256_set1_ps(-0.0), self.0) })
        }
        #[inline(always)]
        fn eq(self, o: Self) -> u32 {
            self.cmp_bits::<_CMP_EQ_OQ>(o)
        }
        #[inline(always)]
        fn ge(self, o: Self) -> u32 {
            self.cmp_bits::<_CMP_GE_OS>(o)
        }
        #[inline(always)]
        fn gt(self, o: Self) -> u32 {
            self.cmp_bits::<_CMP_GT_OS>(o)
        }
        #[inline(always)]
        fn lt(self, o: Self) -> u32 {
            self.cmp_bits::<_CMP_LT_OS>(o)
        }
        #[inline(always)]
        fn finite(self) -> u32 {
            // |x| < inf: false for infinities and NaN
            self.abs()
                .cmp_bits::<_CMP_LT_OQ>(Self::splat(f32::INFINITY))
        }
        #[inline(always)]
        fn sign_bits(self) -> u32 {
            unsafe { _mm256_movemask_ps(self.0) as u32 }
        }
        #[inline(always)]
        fn select(self, o: Self, bits: u32) -> Self {
            unsafe {
                let bit = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
                let b = _mm256_and_si256(_mm256_set1_epi32(bits as i32), bit);
                let off = _mm256_cmpeq_epi32(b, _mm256_setzero_si256());
                M256(_mm256_blendv_ps(self.0, o.0, _mm256_castsi256_ps(off)))
            }
        }
        #[inline(always)]
        fn hmin(self) -> f32 {
            self.reduce(
                #[inline(always)]
                |a, b| unsafe { _mm_min_ps(a, b) },
            )
        }
        #[inline(always)]
        fn hmax(self) -> f32 {
            self.reduce(
                #[inline(always)]
                |a, b| unsafe { _mm_max_ps(a, b) },
            )
        }
    }

    /// The 8-ray test of slot `j` ([`woop_lanes`] on [`M256`]).
    ///
    /// # Safety
    /// Only where AVX2 is present (the AVX2 and AVX-512 queries).
    // `inline(always)` (as the lane operations): with `target_feature` and `inline`, LLVM
    // left it out of line in the AVX2 any-hit packet query (a call per slot, its five
    // results through memory)
    #[inline(always)]
    pub unsafe fn woop8(r: &WoopRay8, rel: &[f32x4; 9], j: usize) -> super::Woop8<M256> {
        unsafe {
            let rel = std::array::from_fn(|c| M256(_mm256_set1_ps(rel[c].as_array()[j])));
            let s = |v: &f32x8| M256(ld(v.as_array()));
            woop_lanes(&rel, s(&r.sx), s(&r.sy), s(&r.sz))
        }
    }
}

/// AVX-512 versions of the per-lane kernels of `node.rs` and `triangle.rs`: the AVX2
/// operations, with compares into mask registers.
#[cfg(target_arch = "x86_64")]
mod avx512 {
    use std::arch::x86_64::*;

    use wide::{f32x4, f32x8};

    use super::super::node::{Node, NodeRay8};
    use super::super::triangle::{Lanes, WoopRay8, woop_lanes};
    use super::avx2::{M256, ld, store};

    // `target_feature` (not `inline(always)`): inlined into the AVX-512 queries, and a
    // single call where a closure of theirs (compiled without AVX-512) uses it
    #[target_feature(enable = "avx512f,avx512vl,avx512dq,avx512bw,avx2,fma")]
    #[inline]
    pub unsafe fn lanes_hit(r8: &NodeRay8, n: &Node, i: usize, cull: f32x8) -> u32 {
        unsafe {
            let p = |k: usize| _mm256_set1_ps(n.plane(k, i));
            let t = |k: usize, o: &f32x8, inv: &f32x8| {
                _mm256_mul_ps(_mm256_sub_ps(p(k), ld(o.as_array())), ld(inv.as_array()))
            };
            let tx0 = t(r8.near[0], &r8.o[0], &r8.inv[0]);
            let ty0 = t(r8.near[1], &r8.o[1], &r8.inv[1]);
            let tz0 = t(r8.near[2], &r8.o[2], &r8.inv[2]);
            let tx1 = t(r8.far[0], &r8.o[0], &r8.inv_far[0]);
            let ty1 = t(r8.far[1], &r8.o[1], &r8.inv_far[1]);
            let tz1 = t(r8.far[2], &r8.o[2], &r8.inv_far[2]);
            let tnear = _mm256_max_ps(
                tx0,
                _mm256_max_ps(ty0, _mm256_max_ps(tz0, ld(r8.tmin.as_array()))),
            );
            let tfar = _mm256_min_ps(
                tx1,
                _mm256_min_ps(ty1, _mm256_min_ps(tz1, ld(cull.as_array()))),
            );
            u32::from(_mm256_cmp_ps_mask::<_CMP_LE_OS>(tnear, tfar))
        }
    }

    /// 8 AVX lanes whose compares give AVX-512 mask registers, for the generic triangle
    /// kernel. Its operations are only reached from [`woop8`] below, which runs only where
    /// AVX-512 is present.
    #[derive(Clone, Copy)]
    struct M256k(__m256);

    lane_op!(M256k, Add, add, _mm256_add_ps);
    lane_op!(M256k, Sub, sub, _mm256_sub_ps);
    lane_op!(M256k, Mul, mul, _mm256_mul_ps);
    lane_op!(M256k, Div, div, _mm256_div_ps);

    // SAFETY (every `unsafe` block of this impl): see the type's comment.
    impl Lanes for M256k {
        type Array = [f32; 8];
        type Mask = __mmask8;
        #[inline(always)]
        fn zero() -> Self {
            M256k(unsafe { _mm256_setzero_ps() })
        }
        #[inline(always)]
        fn to_lanes(self) -> [f32; 8] {
            unsafe { store(self.0) }
        }
        #[inline(always)]
        fn from_lanes(a: [f32; 8]) -> Self {
            M256k(unsafe { ld(&a) })
        }
        #[inline(always)]
        fn eq(self, o: Self) -> __mmask8 {
            unsafe { _mm256_cmp_ps_mask::<_CMP_EQ_OQ>(self.0, o.0) }
        }
        #[inline(always)]
        fn ge(self, o: Self) -> __mmask8 {
            unsafe { _mm256_cmp_ps_mask::<_CMP_GE_OS>(self.0, o.0) }
        }
        #[inline(always)]
        fn le(self, o: Self) -> __mmask8 {
            unsafe { _mm256_cmp_ps_mask::<_CMP_LE_OS>(self.0, o.0) }
        }
        #[inline(always)]
        fn min(self, o: Self) -> Self {
            M256k(unsafe { _mm256_min_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn max(self, o: Self) -> Self {
            M256k(unsafe { _mm256_max_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn and_not(a: __mmask8, b: __mmask8) -> __mmask8 {
            a & !b
        }
        #[inline(always)]
        fn bits(m: __mmask8) -> u32 {
            u32::from(m)
        }
    }

    /// 16 lanes whose compares give AVX-512 mask registers, for the generic triangle kernel
    /// on two slots of a block at once (the 8 rays twice). Its operations are only reached
    /// from [`woop8_pair`] below, which runs only where AVX-512 is present.
    #[derive(Clone, Copy)]
    struct M512k(__m512);

    lane_op!(M512k, Add, add, _mm512_add_ps);
    lane_op!(M512k, Sub, sub, _mm512_sub_ps);
    lane_op!(M512k, Mul, mul, _mm512_mul_ps);
    lane_op!(M512k, Div, div, _mm512_div_ps);

    // SAFETY (every `unsafe` block of this impl): see the type's comment.
    impl Lanes for M512k {
        type Array = [f32; 16];
        type Mask = __mmask16;
        #[inline(always)]
        fn zero() -> Self {
            M512k(unsafe { _mm512_setzero_ps() })
        }
        #[inline(always)]
        fn to_lanes(self) -> [f32; 16] {
            let mut out = [0f32; 16];
            unsafe { _mm512_storeu_ps(out.as_mut_ptr(), self.0) };
            out
        }
        #[inline(always)]
        fn from_lanes(a: [f32; 16]) -> Self {
            M512k(unsafe { _mm512_loadu_ps(a.as_ptr()) })
        }
        #[inline(always)]
        fn eq(self, o: Self) -> __mmask16 {
            unsafe { _mm512_cmp_ps_mask::<_CMP_EQ_OQ>(self.0, o.0) }
        }
        #[inline(always)]
        fn ge(self, o: Self) -> __mmask16 {
            unsafe { _mm512_cmp_ps_mask::<_CMP_GE_OS>(self.0, o.0) }
        }
        #[inline(always)]
        fn le(self, o: Self) -> __mmask16 {
            unsafe { _mm512_cmp_ps_mask::<_CMP_LE_OS>(self.0, o.0) }
        }
        #[inline(always)]
        fn min(self, o: Self) -> Self {
            M512k(unsafe { _mm512_min_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn max(self, o: Self) -> Self {
            M512k(unsafe { _mm512_max_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn and_not(a: __mmask16, b: __mmask16) -> __mmask16 {
            a & !b
        }
        #[inline(always)]
        fn bits(m: __mmask16) -> u32 {
            u32::from(m)
        }
    }

    // `target_feature` (not `inline(always)`): as above
    #[target_feature(enable = "avx512f,avx512vl,avx512dq,avx512bw,avx2,fma")]
    #[inline]
    pub unsafe fn woop8_pair(r: &WoopRay8, rel: &[f32x4; 9], p: usize) -> super::WoopPair<M256> {
        unsafe {
            // lanes 0-7 slot 2p, lanes 8-15 slot 2p + 1 (one permute per coordinate)
            let (a, b) = (2 * p as i32, 2 * p as i32 + 1);
            let idx = _mm512_setr_epi32(a, a, a, a, a, a, a, a, b, b, b, b, b, b, b, b);
            let rel = std::array::from_fn(|c| {
                let v: __m128 = rel[c].into();
                M512k(_mm512_permutexvar_ps(idx, _mm512_castps128_ps512(v)))
            });
            let s = |v: &f32x8| M512k(_mm512_broadcast_f32x8(ld(v.as_array())));
            let (ok, t, v, w, det) = woop_lanes(&rel, s(&r.sx), s(&r.sy), s(&r.sz));
            let lo = |x: M512k| M256(_mm512_castps512_ps256(x.0));
            let hi = |x: M512k| M256(_mm512_extractf32x8_ps::<1>(x.0));
            (
                ok,
                [
                    (lo(t), lo(v), lo(w), lo(det)),
                    (hi(t), hi(v), hi(w), hi(det)),
                ],
            )
        }
    }

    // `target_feature` (not `inline(always)`): as above
    #[target_feature(enable = "avx512f,avx512vl,avx512dq,avx512bw,avx2,fma")]
    #[inline]
    pub unsafe fn woop8(r: &WoopRay8, rel: &[f32x4; 9], j: usize) -> super::Woop8<M256> {
        unsafe {
            let rel = std::array::from_fn(|c| M256k(_mm256_set1_ps(rel[c].as_array()[j])));
            let s = |v: &f32x8| M256k(ld(v.as_array()));
            let (ok, t, v, w, det) = woop_lanes(&rel, s(&r.sx), s(&r.sy), s(&r.sz));
            (ok, M256(t.0), M256(v.0), M256(w.0), M256(det.0))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::triangle::WoopRay8;
    use crate::accel::triangle::tests::lanes_with_a_nan_edge;

    /// The 8-ray tests of every kernel (and AVX-512's two-slot test) on the slots of
    /// `lanes_with_a_nan_edge`, all 8 rays alike: slot 0 has a NaN edge function that passes the
    /// sign test, slot 1 is a hit at `t = 2`, slots 2 and 3 are misses.
    #[test]
    fn every_kernel_rejects_a_nan_edge_function_in_its_8_ray_test() {
        let rel = lanes_with_a_nan_edge().map(f32x4::from);
        let r = WoopRay8 {
            org: [0.0; 3],
            k: [0, 1, 2],
            sx: f32x8::ZERO,
            sy: f32x8::ZERO,
            sz: f32x8::ONE,
        };
        for kernel in Kernel::supported() {
            let slots: Vec<(u32, [f32; 8])> = (0..4)
                .map(|j| {
                    dispatch!(kernel, I => {
                        let (m, t, ..) = I::woop8(&r, &rel, j);
                        (m, t.store())
                    })
                })
                .collect();
            let name = kernel.name();
            assert_eq!(slots[0].0, 0, "{name}: the NaN slot");
            assert_eq!(slots[1], (0xff, [2.0; 8]), "{name}: the hit slot");
            assert_eq!((slots[2].0, slots[3].0), (0, 0), "{name}: the missed slots");
            let pairs: Vec<u32> = (0..2)
                .map(|p| dispatch!(kernel, I => I::woop8_pair(&r, &rel, p).0))
                .collect();
            assert_eq!(pairs, [0xff00, 0], "{name}: two slots at a time");
        }
    }
}
