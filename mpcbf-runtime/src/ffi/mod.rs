//! The C ABI of generated controllers, written once.
//!
//! A controller generated with the C API (`mpcbf-gen --c-api`,
//! `Builder::c_api`) has a `c_api` module of thin `extern "C"` functions,
//! each a call into this module with the system's type and sizes. The
//! header the generator writes beside it declares the same functions and
//! the `#[repr(C)]` types below under the system's prefix
//! (`linear2d_status`, `linear2d_settings`, …).
//!
//! What holds at this boundary, whatever C passes in:
//! - A null or misaligned pointer, storage that was never initialized (or
//!   was copied elsewhere after [`init`]) and settings out of range come
//!   back as a [`CStatus`]; nothing is read or written through such a
//!   pointer.
//! - Inputs are copied in and results copied out through fixed-size
//!   arrays, so the caller's arrays may overlap (`x` and `u_out` the same
//!   buffer, say) without undefined behaviour.
//! - Nothing allocates, and no entry point can panic (the link check in
//!   `tests/panic-check` calls every one of them).
//!
//! Storage: [`Slot`] holds the controller and its workspace. The
//! controller borrows the workspace inside the same slot, so a slot must
//! stay where [`init`] put it; each call checks that it has not moved by
//! comparing the address recorded at `init` (and reports
//! [`CStatus::NotInitialized`] if it has). Every access goes through raw
//! pointers to single fields, so the workspace borrow and the slot never
//! alias as references.

use core::mem::{MaybeUninit, align_of, size_of};
use core::ptr::{addr_of, addr_of_mut};

use crate::controller::{Controller, ReferenceError, Settings, Status};
use crate::model::Goal;
use crate::model::Model;

mod stateless;
pub use stateless::{field, model_step, safe_margin, status_name};

/// What a C entry point returns. `Ok` is for calls that are not control
/// steps; a step returns one of the step outcomes `Optimal` to
/// `InvalidState` (the Rust [`Status`] without its fields, which
/// [`CStepInfo`] carries), or an API error from `NullPointer` on.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CStatus {
    /// Done (init, reset, plan, info, settings, model step).
    Ok = 0,
    /// [`Status::Optimal`]: a new plan was verified and its first input
    /// applied. Certified.
    Optimal = 1,
    /// [`Status::Fallback`]: the previous plan, shifted (Theorem 1).
    /// Certified.
    Fallback = 2,
    /// [`Status::BackupLaw`]: a terminal set's local law. Certified.
    BackupLaw = 3,
    /// [`Status::Follower`]: the route follower's own verified plan.
    /// Certified.
    Follower = 4,
    /// The lab's `Status::HorizonOnly` (terminal sets switched off;
    /// verified over the horizon only, not certified beyond it). Firmware
    /// never sees it, and the header leaves code 5 out.
    #[cfg(feature = "lab")]
    HorizonOnly = 5,
    /// [`Status::NotCertified`]: no verified plan; a best-effort input
    /// within the input bounds. Not certified.
    NotCertified = 6,
    /// [`Status::InvalidState`]: the state (or reference) held NaN or
    /// infinity; the middle-of-the-box fallback input was written.
    InvalidState = 7,
    /// A pointer argument that must not be null was null.
    NullPointer = 16,
    /// A pointer was not aligned for its type (the storage for
    /// [`storage_align`], arrays of doubles for `double`).
    Misaligned = 17,
    /// The storage was not initialized by `init`, or was moved or copied
    /// after it.
    NotInitialized = 18,
    /// A setting was out of range (see [`CSettings`]); nothing changed.
    InvalidSettings = 19,
    /// There is no verified plan to read (before the first certified step,
    /// after a reset, or after a step that kept none).
    NoPlan = 20,
    /// `set_goal` named a goal the controller does not have; it keeps the
    /// goal it had.
    UnknownGoal = 21,
    /// `set_reference` got NaN or infinity; the controller keeps what it
    /// tracked before.
    InvalidReference = 22,
}

impl CStatus {
    /// Every status with the name the header gives it (without the
    /// system's prefix), in code order: the one table `from_code` and
    /// `name` read.
    pub const NAMED: [(CStatus, &'static core::ffi::CStr); 14] = [
        (CStatus::Ok, c"OK"),
        (CStatus::Optimal, c"OPTIMAL"),
        (CStatus::Fallback, c"FALLBACK"),
        (CStatus::BackupLaw, c"BACKUP_LAW"),
        (CStatus::Follower, c"FOLLOWER"),
        (CStatus::NotCertified, c"NOT_CERTIFIED"),
        (CStatus::InvalidState, c"INVALID_STATE"),
        (CStatus::NullPointer, c"NULL_POINTER"),
        (CStatus::Misaligned, c"MISALIGNED"),
        (CStatus::NotInitialized, c"NOT_INITIALIZED"),
        (CStatus::InvalidSettings, c"INVALID_SETTINGS"),
        (CStatus::NoPlan, c"NO_PLAN"),
        (CStatus::UnknownGoal, c"UNKNOWN_GOAL"),
        (CStatus::InvalidReference, c"INVALID_REFERENCE"),
    ];

    /// The status with C code `code`, if there is one. C passes an enum as
    /// an int that may hold any value, so codes arrive as `i32`.
    pub fn from_code(code: i32) -> Option<CStatus> {
        CStatus::NAMED
            .iter()
            .map(|(s, _)| *s)
            .find(|s| *s as i32 == code)
    }

    /// The name the header gives the status (`OPTIMAL`, `NULL_POINTER`, …).
    pub fn name(self) -> &'static core::ffi::CStr {
        CStatus::NAMED
            .iter()
            .find(|(s, _)| *s == self)
            .map_or(c"UNKNOWN", |(_, n)| n)
    }

    /// The C code of a step's [`Status`].
    pub fn of(s: &Status) -> CStatus {
        match s {
            Status::Optimal { .. } => CStatus::Optimal,
            Status::Fallback { .. } => CStatus::Fallback,
            Status::BackupLaw { .. } => CStatus::BackupLaw,
            Status::Follower { .. } => CStatus::Follower,
            #[cfg(feature = "lab")]
            Status::HorizonOnly { .. } => CStatus::HorizonOnly,
            Status::NotCertified { .. } => CStatus::NotCertified,
            Status::InvalidState => CStatus::InvalidState,
        }
    }
}

/// [`Settings`] as C sees them: counts as `uint32_t`, flags as `uint8_t`
/// (any nonzero value is true, so no C value is undefined behaviour here).
/// [`default_settings`] fills in the defaults; the fields mean what the
/// Rust fields of the same names mean.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CSettings {
    /// Interior-point iterations per subproblem, at most: 1 to 1000.
    pub max_iter: u32,
    /// Sequential-convex rounds per terminal set: 1 to 100.
    pub scp_iters: u32,
    /// Relative residual tolerance: finite, in (0, 1).
    pub tol: f64,
    /// Duality-gap tolerance: finite, in (0, 1).
    pub gap_tol: f64,
    /// Safe-set tightening in the subproblems: finite, ≥ 0.
    pub safe_margin: f64,
    /// Terminal-set tightening in the subproblems: finite, ≥ 0.
    pub terminal_margin: f64,
    /// Filter-mode input regularization: finite, ≥ 0.
    pub filter_regularization: f64,
    /// Separate primal and dual step lengths on cold starts.
    pub split_cold: u8,
}

impl CSettings {
    /// The C view of Rust settings.
    pub fn from_settings(s: &Settings) -> CSettings {
        let count = |n: usize| u32::try_from(n).unwrap_or(u32::MAX);
        CSettings {
            max_iter: count(s.solver.max_iter),
            scp_iters: count(s.scp_iters),
            tol: s.solver.tol,
            gap_tol: s.solver.gap_tol,
            safe_margin: s.safe_margin,
            terminal_margin: s.terminal_margin,
            filter_regularization: s.filter_regularization,
            split_cold: s.solver.split_cold as u8,
        }
    }

    /// The Rust settings, or `None` when a field is out of its range: the
    /// counts bound a step's work, and a NaN or negative tolerance would
    /// make the solver's stopping test meaningless.
    pub fn to_settings(&self) -> Option<Settings> {
        let unit = |v: f64| v.is_finite() && v > 0.0 && v < 1.0;
        let margin = |v: f64| v.is_finite() && v >= 0.0;
        let ok = (1..=1000).contains(&self.max_iter)
            && (1..=100).contains(&self.scp_iters)
            && unit(self.tol)
            && unit(self.gap_tol)
            && margin(self.safe_margin)
            && margin(self.terminal_margin)
            && margin(self.filter_regularization);
        if !ok {
            return None;
        }
        let mut s = Settings::default();
        s.solver.max_iter = self.max_iter as usize;
        s.solver.tol = self.tol;
        s.solver.gap_tol = self.gap_tol;
        s.solver.split_cold = self.split_cold != 0;
        s.scp_iters = self.scp_iters as usize;
        s.safe_margin = self.safe_margin;
        s.terminal_margin = self.terminal_margin;
        s.filter_regularization = self.filter_regularization;
        Some(s)
    }
}

/// What the last step did, beyond its [`CStatus`]: the fields of the Rust
/// [`Status`] and the controller's probes, with `-1` for "none".
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CStepInfo {
    /// For `NotCertified`, the least terminal violation of the best-effort
    /// plan; 0 otherwise. Never NaN.
    pub terminal_violation: f64,
    /// The last step's status (`Ok` before the first step or after a
    /// reset).
    pub status: CStatus,
    /// The terminal set of the applied plan or law; -1 when none.
    pub set: i32,
    /// Interior-point iterations of the step, over all subproblems.
    pub iterations: u32,
    /// Convex subproblems the step solved.
    pub subproblems: u32,
    /// For `Fallback`, steps since the last solve; 0 otherwise.
    pub steps_since_solve: u32,
    /// The island the stage costs tracked on the route; -1: the goal.
    pub waypoint: i32,
    /// The route follower's bound on the steps left to the goal (within
    /// the spec's goal tolerance; docs/routing.md, "Arrival"); -1 when
    /// nothing is proven.
    pub arrival: i32,
    /// 1 when the step's certificate holds for every disturbance in the
    /// declared bound, 0 otherwise.
    pub robust: u8,
}

/// Marks an initialized slot, combined with its address.
const TAG: usize = 0x6d70_6362_665f_c0de_u64 as usize;

/// A controller and its workspace of `W` floats, as C stores it: an opaque
/// block of [`storage_size`] bytes aligned to [`storage_align`].
#[repr(C)]
pub struct Slot<M: Model, const W: usize> {
    /// `TAG ^ address` once initialized.
    tag: usize,
    /// The last step's status, `None` before the first.
    last: Option<Status>,
    /// Written by [`init`]; borrows `buf`.
    controller: MaybeUninit<Controller<'static, M>>,
    /// The workspace.
    buf: [f64; W],
}

/// The bytes a slot takes.
pub const fn storage_size<M: Model, const W: usize>() -> usize {
    size_of::<Slot<M, W>>()
}

/// The alignment a slot needs.
pub const fn storage_align<M: Model, const W: usize>() -> usize {
    align_of::<Slot<M, W>>()
}

/// Whether `p` is non-null and aligned for `T`, as a status.
fn check<T>(p: *const T) -> Result<(), CStatus> {
    if p.is_null() {
        Err(CStatus::NullPointer)
    } else if (p as usize) % align_of::<T>() != 0 {
        Err(CStatus::Misaligned)
    } else {
        Ok(())
    }
}

/// Whether `slot` holds a controller that [`init`] put at this address.
///
/// # Safety
/// `slot`, when non-null and aligned, points to `storage_size` readable
/// bytes that no call changes meanwhile.
unsafe fn initialized<M: Model, const W: usize>(slot: *const Slot<M, W>) -> Result<(), CStatus> {
    check(slot)?;
    // SAFETY: the caller's contract; the tag is a plain integer, so any
    // bytes are a valid value.
    let tag = unsafe { addr_of!((*slot).tag).read() };
    if tag == TAG ^ (slot as usize) {
        Ok(())
    } else {
        Err(CStatus::NotInitialized)
    }
}

/// The controller of an initialized slot that has not moved.
///
/// # Safety
/// As [`initialized`], and the bytes are writable and used by no other
/// call at the same time.
unsafe fn controller<'a, M: Model, const W: usize>(
    slot: *mut Slot<M, W>,
) -> Result<&'a mut Controller<'static, M>, CStatus> {
    // SAFETY: the caller's contract. The tag says `init` wrote this
    // controller here, at this address; it is reached through its own
    // field only.
    unsafe {
        initialized(slot)?;
        Ok((*addr_of_mut!((*slot).controller)).assume_init_mut())
    }
}

/// The controller of an initialized slot, shared, for the read-only calls.
///
/// # Safety
/// As [`initialized`].
unsafe fn controller_ref<'a, M: Model, const W: usize>(
    slot: *const Slot<M, W>,
) -> Result<&'a Controller<'static, M>, CStatus> {
    // SAFETY: as in `controller`.
    unsafe {
        initialized(slot)?;
        Ok((*addr_of!((*slot).controller)).assume_init_ref())
    }
}

/// Reads `N` doubles from a C array.
///
/// # Safety
/// `p`, when non-null and aligned, points to `N` readable doubles.
unsafe fn read<const N: usize>(p: *const f64) -> Result<[f64; N], CStatus> {
    check(p)?;
    // SAFETY: the caller's contract; a copy, so `p` may overlap outputs.
    Ok(unsafe { p.cast::<[f64; N]>().read() })
}

/// Writes `N` doubles to a C array.
///
/// # Safety
/// `p` was checked by [`check`] and points to `N` writable doubles.
unsafe fn write<const N: usize>(p: *mut f64, v: &[f64; N]) {
    // SAFETY: the caller's contract.
    unsafe { p.cast::<[f64; N]>().write(*v) }
}

/// Fills `out` with the default settings.
///
/// # Safety
/// `out`, when non-null and aligned, points to a writable [`CSettings`].
pub unsafe fn default_settings(out: *mut CSettings) -> CStatus {
    if let Err(e) = check(out) {
        return e;
    }
    // SAFETY: checked non-null and aligned; the caller's contract.
    unsafe { out.write(CSettings::from_settings(&Settings::default())) };
    CStatus::Ok
}

/// Builds the controller in `slot` with `settings` (null: the defaults).
/// The slot's previous contents, if any, are forgotten.
///
/// # Safety
/// `slot`, when non-null and aligned, points to `storage_size` writable
/// bytes that stay there, unmoved, for as long as the controller is used;
/// `settings`, when non-null and aligned, to a readable [`CSettings`].
pub unsafe fn init<M: Model + Default, const W: usize>(
    slot: *mut Slot<M, W>,
    settings: *const CSettings,
) -> CStatus {
    if let Err(e) = check(slot) {
        return e;
    }
    let settings = if settings.is_null() {
        Settings::default()
    } else {
        if let Err(e) = check(settings) {
            return e;
        }
        // SAFETY: checked; the caller's contract. Every bit pattern is a
        // valid `CSettings` (integers and floats only).
        match unsafe { settings.read() }.to_settings() {
            Some(s) => s,
            None => return CStatus::InvalidSettings,
        }
    };
    // SAFETY: `slot` points to writable storage (the caller's contract),
    // each field is reached by its own raw pointer, and the workspace is
    // zeroed before a reference to it is made. The `'static` borrow is the
    // C contract: the slot outlives its use and does not move (checked by
    // the tag on every call).
    unsafe {
        addr_of_mut!((*slot).tag).write(0);
        addr_of_mut!((*slot).last).write(None);
        let buf = addr_of_mut!((*slot).buf);
        buf.write_bytes(0, 1);
        let buf: &'static mut [f64] = &mut *buf;
        match Controller::new(M::default(), buf, settings) {
            Ok(c) => {
                addr_of_mut!((*slot).controller).write(MaybeUninit::new(c));
                addr_of_mut!((*slot).tag).write(TAG ^ (slot as usize));
                CStatus::Ok
            }
            // The generated dimensions always fit; a value all the same.
            Err(_) => CStatus::InvalidSettings,
        }
    }
}

/// One control step (eq. 9): reads `NX` doubles at `x`, writes `NU` at
/// `u_out`.
///
/// # Safety
/// As [`init`] for `slot`; `x` points to `NX` readable doubles and `u_out`
/// to `NU` writable ones (they may overlap).
pub unsafe fn step<M: Model, const W: usize, const NX: usize, const NU: usize>(
    slot: *mut Slot<M, W>,
    x: *const f64,
    u_out: *mut f64,
) -> CStatus {
    // SAFETY: the caller's contract.
    unsafe { call::<M, W, NX, NU>(slot, x, None, u_out) }
}

/// One safety-filter step (eq. 10): as [`step`], with `NU` doubles of
/// reference input at `u_ref`.
///
/// # Safety
/// As [`step`]; `u_ref` points to `NU` readable doubles.
pub unsafe fn filter<M: Model, const W: usize, const NX: usize, const NU: usize>(
    slot: *mut Slot<M, W>,
    x: *const f64,
    u_ref: *const f64,
    u_out: *mut f64,
) -> CStatus {
    if u_ref.is_null() {
        return CStatus::NullPointer;
    }
    // SAFETY: the caller's contract.
    unsafe { call::<M, W, NX, NU>(slot, x, Some(u_ref), u_out) }
}

/// The body of [`step`] and [`filter`].
///
/// # Safety
/// As [`filter`].
#[inline(always)]
unsafe fn call<M: Model, const W: usize, const NX: usize, const NU: usize>(
    slot: *mut Slot<M, W>,
    x: *const f64,
    u_ref: Option<*const f64>,
    u_out: *mut f64,
) -> CStatus {
    if let Err(e) = check(u_out) {
        return e;
    }
    // SAFETY: the caller's contract, for every pointer.
    unsafe {
        let c = match controller(slot) {
            Ok(c) => c,
            Err(e) => return e,
        };
        let x: [f64; NX] = match read(x) {
            Ok(x) => x,
            Err(e) => return e,
        };
        let mut u = [0.0; NU];
        let status = match u_ref {
            None => c.step(&x, &mut u),
            Some(r) => match read::<NU>(r) {
                Ok(r) => c.filter(&x, &r, &mut u),
                Err(e) => return e,
            },
        };
        write(u_out, &u);
        addr_of_mut!((*slot).last).write(Some(status));
        CStatus::of(&status)
    }
}

/// Forgets the plan and the previous input, as [`Controller::reset`].
///
/// # Safety
/// As [`init`] for `slot`.
pub unsafe fn reset<M: Model, const W: usize>(slot: *mut Slot<M, W>) -> CStatus {
    // SAFETY: the caller's contract.
    unsafe {
        match controller(slot) {
            Ok(c) => c.reset(),
            Err(e) => return e,
        }
        addr_of_mut!((*slot).last).write(None);
    }
    CStatus::Ok
}

/// Sends the controller to goal `goal` (the header's `GOAL_…` constants),
/// as [`Controller::set_goal`]: `UnknownGoal` for one it does not have.
///
/// # Safety
/// As [`init`] for `slot`.
pub unsafe fn set_goal<M: Model, const W: usize>(slot: *mut Slot<M, W>, goal: i32) -> CStatus {
    // SAFETY: the caller's contract.
    let c = match unsafe { controller(slot) } {
        Ok(c) => c,
        Err(e) => return e,
    };
    let Ok(g) = usize::try_from(goal) else {
        return CStatus::UnknownGoal;
    };
    match c.set_goal(Goal(g)) {
        Ok(()) => CStatus::Ok,
        Err(_) => CStatus::UnknownGoal,
    }
}

/// Makes the stage costs track a reference, as
/// [`Controller::set_reference`]: `XS = (N + 1)·NX` states at `x_ref` and
/// `US = N·NU` inputs at `u_ref`, copied in. `InvalidReference` for NaN or
/// infinity, and the controller keeps what it tracked.
///
/// # Safety
/// As [`init`] for `slot`; `x_ref` and `u_ref` point to `XS` and `US`
/// readable doubles.
pub unsafe fn set_reference<M: Model, const W: usize, const XS: usize, const US: usize>(
    slot: *mut Slot<M, W>,
    x_ref: *const f64,
    u_ref: *const f64,
) -> CStatus {
    // SAFETY: the caller's contract, for every pointer.
    unsafe {
        let c = match controller(slot) {
            Ok(c) => c,
            Err(e) => return e,
        };
        let (xs, us) = match (read::<XS>(x_ref), read::<US>(u_ref)) {
            (Ok(xs), Ok(us)) => (xs, us),
            (Err(e), _) | (_, Err(e)) => return e,
        };
        match c.set_reference(&xs, &us) {
            Ok(()) => CStatus::Ok,
            Err(ReferenceError::NotFinite) => CStatus::InvalidReference,
            // The lengths are the generated constants; a value all the same.
            Err(ReferenceError::WrongLength) => CStatus::InvalidReference,
        }
    }
}

/// Goes back to tracking the goal, as [`Controller::clear_reference`].
///
/// # Safety
/// As [`init`] for `slot`.
pub unsafe fn clear_reference<M: Model, const W: usize>(slot: *mut Slot<M, W>) -> CStatus {
    // SAFETY: the caller's contract.
    match unsafe { controller(slot) } {
        Ok(c) => {
            c.clear_reference();
            CStatus::Ok
        }
        Err(e) => e,
    }
}

/// Copies the current verified plan: `(N + 1)·NX` predicted states to
/// `states`, `N·NU` inputs to `inputs` and its terminal set to `set`; any of
/// the three may be null to skip it.
///
/// # Safety
/// As [`init`] for `slot`; each non-null output points to as many writable
/// values as it receives.
pub unsafe fn plan<M: Model, const W: usize, const XS: usize, const US: usize>(
    slot: *const Slot<M, W>,
    states: *mut f64,
    inputs: *mut f64,
    set: *mut u32,
) -> CStatus {
    // SAFETY: the caller's contract.
    let c = match unsafe { controller_ref(slot) } {
        Ok(c) => c,
        Err(e) => return e,
    };
    // Each output may be null (skipped), but not misaligned.
    let misaligned = Err(CStatus::Misaligned);
    if check(states) == misaligned || check(inputs) == misaligned || check(set) == misaligned {
        return CStatus::Misaligned;
    }
    let Some(p) = c.plan() else {
        return CStatus::NoPlan;
    };
    let (Ok(xs), Ok(us)) = (
        <&[f64; XS]>::try_from(p.states),
        <&[f64; US]>::try_from(p.inputs),
    ) else {
        // A horizon-only plan has the same lengths; unreachable, but a
        // value all the same.
        return CStatus::NoPlan;
    };
    // SAFETY: each pointer is non-null (tested here) and aligned (tested
    // above); the caller's contract for the lengths.
    unsafe {
        if !states.is_null() {
            write(states, xs);
        }
        if !inputs.is_null() {
            write(inputs, us);
        }
        if !set.is_null() {
            set.write(u32::try_from(p.set).unwrap_or(u32::MAX));
        }
    }
    CStatus::Ok
}

/// Fills `out` with what the last step did.
///
/// # Safety
/// As [`init`] for `slot`; `out`, when non-null and aligned, points to a
/// writable [`CStepInfo`].
pub unsafe fn info<M: Model, const W: usize>(
    slot: *const Slot<M, W>,
    out: *mut CStepInfo,
) -> CStatus {
    if let Err(e) = check(out) {
        return e;
    }
    // SAFETY: the caller's contract.
    let c = match unsafe { controller_ref(slot) } {
        Ok(c) => c,
        Err(e) => return e,
    };
    // SAFETY: initialized (the tag was checked), read through its field.
    let last = unsafe { addr_of!((*slot).last).read() };
    let index = |v: Option<usize>| v.and_then(|v| i32::try_from(v).ok()).unwrap_or(-1);
    let count = |v: usize| u32::try_from(v).unwrap_or(u32::MAX);
    let work = c.work();
    let mut i = CStepInfo {
        terminal_violation: 0.0,
        status: last.as_ref().map_or(CStatus::Ok, CStatus::of),
        set: -1,
        iterations: count(work.iterations),
        subproblems: count(work.subproblems),
        steps_since_solve: 0,
        waypoint: index(c.waypoint()),
        arrival: index(c.arrival()),
        robust: last.as_ref().is_some_and(Status::is_robust) as u8,
    };
    match last {
        Some(
            Status::Optimal { set, .. }
            | Status::BackupLaw { set, .. }
            | Status::Follower { set, .. },
        ) => i.set = index(Some(set)),
        Some(Status::Fallback {
            set,
            steps_since_solve,
            ..
        }) => {
            i.set = index(Some(set));
            i.steps_since_solve = count(steps_since_solve);
        }
        Some(Status::NotCertified { terminal_violation }) if terminal_violation.is_finite() => {
            i.terminal_violation = terminal_violation;
        }
        _ => {}
    }
    if last.is_none() {
        i.iterations = 0;
        i.subproblems = 0;
    }
    // SAFETY: checked non-null and aligned; the caller's contract.
    unsafe { out.write(i) };
    CStatus::Ok
}
