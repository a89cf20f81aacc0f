//! Raw bindings to the C interface (`IpStdCInterface.h`) of the system Ipopt, version 3.11.
//!
//! Hand-written from Debian bookworm's `coinor-libipopt-dev` 3.11.9 headers, so the crate builds
//! without libclang. Nothing here is safe to call casually: see the `ipopt` crate (in
//! `ipopt-sys/ipopt`) for the safe layer. The build script refuses Ipopt 3.14 and later, whose C
//! interface passes `bool` (one byte) where 3.11 passes a 4-byte `int`.
#![allow(non_camel_case_types, non_snake_case, non_upper_case_globals)]

use std::os::raw::{c_char, c_int, c_void};

/// Ipopt's floating-point type (`Number`).
pub type Number = f64;
/// Ipopt's index type (`Index`).
pub type Index = c_int;
/// Ipopt's integer type (`Int`).
pub type Int = c_int;
/// Ipopt 3.11's boolean: a 4-byte `int`, `TRUE` = 1, `FALSE` = 0.
pub type Bool = c_int;
/// `TRUE` of the C interface.
pub const TRUE: Bool = 1;
/// `FALSE` of the C interface.
pub const FALSE: Bool = 0;
/// Opaque user data handed back to every callback.
pub type UserDataPtr = *mut c_void;

/// Opaque problem object of the C interface.
#[repr(C)]
pub struct IpoptProblemInfo {
    _private: [u8; 0],
}
/// Pointer to an Ipopt problem (`IpoptProblem`).
pub type IpoptProblem = *mut IpoptProblemInfo;

/// Objective value callback.
pub type Eval_F_CB = Option<
    unsafe extern "C" fn(
        n: Index,
        x: *mut Number,
        new_x: Bool,
        obj_value: *mut Number,
        user_data: UserDataPtr,
    ) -> Bool,
>;
/// Objective gradient callback.
pub type Eval_Grad_F_CB = Option<
    unsafe extern "C" fn(
        n: Index,
        x: *mut Number,
        new_x: Bool,
        grad_f: *mut Number,
        user_data: UserDataPtr,
    ) -> Bool,
>;
/// Constraint values callback.
pub type Eval_G_CB = Option<
    unsafe extern "C" fn(
        n: Index,
        x: *mut Number,
        new_x: Bool,
        m: Index,
        g: *mut Number,
        user_data: UserDataPtr,
    ) -> Bool,
>;
/// Constraint Jacobian callback: structure when `values` is null, values otherwise.
pub type Eval_Jac_G_CB = Option<
    unsafe extern "C" fn(
        n: Index,
        x: *mut Number,
        new_x: Bool,
        m: Index,
        nele_jac: Index,
        iRow: *mut Index,
        jCol: *mut Index,
        values: *mut Number,
        user_data: UserDataPtr,
    ) -> Bool,
>;
/// Hessian of the Lagrangian callback: structure when `values` is null, values otherwise.
pub type Eval_H_CB = Option<
    unsafe extern "C" fn(
        n: Index,
        x: *mut Number,
        new_x: Bool,
        obj_factor: Number,
        m: Index,
        lambda: *mut Number,
        new_lambda: Bool,
        nele_hess: Index,
        iRow: *mut Index,
        jCol: *mut Index,
        values: *mut Number,
        user_data: UserDataPtr,
    ) -> Bool,
>;
/// Intermediate callback, called once per iteration; returning `FALSE` stops the solve
/// with [`status::User_Requested_Stop`].
pub type Intermediate_CB = Option<
    unsafe extern "C" fn(
        alg_mod: Index,
        iter_count: Index,
        obj_value: Number,
        inf_pr: Number,
        inf_du: Number,
        mu: Number,
        d_norm: Number,
        regularization_size: Number,
        alpha_du: Number,
        alpha_pr: Number,
        ls_trials: Index,
        user_data: UserDataPtr,
    ) -> Bool,
>;

/// Return status of [`IpoptSolve`] (`enum ApplicationReturnStatus`, an `int` in C).
pub type ApplicationReturnStatus = c_int;

/// The values of `enum ApplicationReturnStatus` (IpReturnCodes_inc.h).
pub mod status {
    // The enumerators of the C header, one for one: their names are their documentation.
    #![allow(missing_docs)]
    use super::ApplicationReturnStatus as S;
    pub const Solve_Succeeded: S = 0;
    pub const Solved_To_Acceptable_Level: S = 1;
    pub const Infeasible_Problem_Detected: S = 2;
    pub const Search_Direction_Becomes_Too_Small: S = 3;
    pub const Diverging_Iterates: S = 4;
    pub const User_Requested_Stop: S = 5;
    pub const Feasible_Point_Found: S = 6;
    pub const Maximum_Iterations_Exceeded: S = -1;
    pub const Restoration_Failed: S = -2;
    pub const Error_In_Step_Computation: S = -3;
    pub const Maximum_CpuTime_Exceeded: S = -4;
    pub const Not_Enough_Degrees_Of_Freedom: S = -10;
    pub const Invalid_Problem_Definition: S = -11;
    pub const Invalid_Option: S = -12;
    pub const Invalid_Number_Detected: S = -13;
    pub const Unrecoverable_Exception: S = -100;
    pub const NonIpopt_Exception_Thrown: S = -101;
    pub const Insufficient_Memory: S = -102;
    pub const Internal_Error: S = -199;
}

/// `enum AlgorithmMode`, the `alg_mod` argument of the intermediate callback.
pub mod algorithm_mode {
    /// Regular iterations.
    pub const RegularMode: super::Index = 0;
    /// Restoration phase.
    pub const RestorationPhaseMode: super::Index = 1;
}

/// The Ipopt version the build script found and linked against, e.g. `"3.11.9"`.
pub const LINKED_VERSION: &str = env!("IPOPT_SYS_LINKED_VERSION");

extern "C" {
    /// Creates a problem; returns null on invalid sizes. Bounds arrays are copied.
    pub fn CreateIpoptProblem(
        n: Index,
        x_L: *mut Number,
        x_U: *mut Number,
        m: Index,
        g_L: *mut Number,
        g_U: *mut Number,
        nele_jac: Index,
        nele_hess: Index,
        index_style: Index,
        eval_f: Eval_F_CB,
        eval_g: Eval_G_CB,
        eval_grad_f: Eval_Grad_F_CB,
        eval_jac_g: Eval_Jac_G_CB,
        eval_h: Eval_H_CB,
    ) -> IpoptProblem;
    /// Frees a problem created by [`CreateIpoptProblem`] (this also tears down MUMPS).
    pub fn FreeIpoptProblem(ipopt_problem: IpoptProblem);
    /// Sets a string option; `FALSE` for an unknown keyword or a wrong type.
    pub fn AddIpoptStrOption(
        ipopt_problem: IpoptProblem,
        keyword: *mut c_char,
        val: *mut c_char,
    ) -> Bool;
    /// Sets a numeric option; `FALSE` for an unknown keyword or a wrong type.
    pub fn AddIpoptNumOption(
        ipopt_problem: IpoptProblem,
        keyword: *mut c_char,
        val: Number,
    ) -> Bool;
    /// Sets an integer option; `FALSE` for an unknown keyword or a wrong type.
    pub fn AddIpoptIntOption(ipopt_problem: IpoptProblem, keyword: *mut c_char, val: Int) -> Bool;
    /// Opens an additional output file with its own print level.
    pub fn OpenIpoptOutputFile(
        ipopt_problem: IpoptProblem,
        file_name: *mut c_char,
        print_level: Int,
    ) -> Bool;
    /// Sets user scaling factors (null arrays mean no scaling for that block).
    pub fn SetIpoptProblemScaling(
        ipopt_problem: IpoptProblem,
        obj_scaling: Number,
        x_scaling: *mut Number,
        g_scaling: *mut Number,
    ) -> Bool;
    /// Installs the intermediate callback.
    pub fn SetIntermediateCallback(
        ipopt_problem: IpoptProblem,
        intermediate_cb: Intermediate_CB,
    ) -> Bool;
    /// Solves the problem. `x` is the start and the result; the multiplier arrays are read as the
    /// start when `warm_start_init_point` is `yes` (then none may be null) and written on return.
    pub fn IpoptSolve(
        ipopt_problem: IpoptProblem,
        x: *mut Number,
        g: *mut Number,
        obj_val: *mut Number,
        mult_g: *mut Number,
        mult_x_L: *mut Number,
        mult_x_U: *mut Number,
        user_data: UserDataPtr,
    ) -> ApplicationReturnStatus;
}

/// The persistent application of `src/shim.cpp`: one `IpoptApplication` kept alive across
/// solves, and a `TNLP` that reads the bounds and the starting point of each solve from the
/// caller's buffers and forwards to the callbacks of the C interface.
///
/// A solve is `uavtraj_ipopt_app_reset` (no option left from the last solve, the journals of a new
/// application), the options (`uavtraj_ipopt_app_set_*`), then `uavtraj_ipopt_app_solve`
/// (`Initialize` and `OptimizeTNLP`, as `IpoptSolve` does). No C++ exception crosses these
/// functions: each catches everything and returns a status.
pub mod shim {
    use super::*;

    /// One solve's problem and buffers, all owned by the caller and valid during
    /// [`uavtraj_ipopt_app_solve`] (`struct UavtrajIpoptNlp` of shim.cpp).
    #[repr(C)]
    #[derive(Debug, Clone, Copy)]
    pub struct UavtrajIpoptNlp {
        /// Number of variables (≥ 1).
        pub n: Index,
        /// Number of constraints.
        pub m: Index,
        /// Nonzeros of the constraint Jacobian.
        pub nele_jac: Index,
        /// Nonzeros of the lower triangle of the Lagrangian's Hessian.
        pub nele_hess: Index,
        /// Variable lower bounds (n numbers).
        pub x_l: *const Number,
        /// Variable upper bounds (n numbers).
        pub x_u: *const Number,
        /// Constraint lower bounds (m numbers).
        pub g_l: *const Number,
        /// Constraint upper bounds (m numbers).
        pub g_u: *const Number,
        /// Starting point on entry, final point on return (n numbers).
        pub x: *mut Number,
        /// Lower-bound multipliers: read on warm starts, written on return (n numbers).
        pub z_l: *mut Number,
        /// Upper-bound multipliers: read on warm starts, written on return (n numbers).
        pub z_u: *mut Number,
        /// Constraint multipliers: read on warm starts, written on return (m numbers).
        pub lambda: *mut Number,
        /// Constraint values at the final point (m numbers).
        pub g: *mut Number,
        /// Objective at the final point.
        pub obj: *mut Number,
        /// Objective callback.
        pub eval_f: Eval_F_CB,
        /// Constraints callback.
        pub eval_g: Eval_G_CB,
        /// Gradient callback.
        pub eval_grad_f: Eval_Grad_F_CB,
        /// Jacobian callback.
        pub eval_jac_g: Eval_Jac_G_CB,
        /// Hessian callback.
        pub eval_h: Eval_H_CB,
        /// Intermediate callback (may be `None`).
        pub intermediate: Intermediate_CB,
        /// Handed back to every callback.
        pub user_data: UserDataPtr,
    }

    extern "C" {
        /// A new `IpoptApplication` (this registers all of Ipopt's options), or null if Ipopt
        /// threw.
        pub fn uavtraj_ipopt_app_new() -> *mut c_void;
        /// Destroys an application and the algorithm objects of its last solve (with MUMPS: its
        /// MUMPS instance). 0 on success.
        pub fn uavtraj_ipopt_app_free(app: *mut c_void) -> c_int;
        /// Clears every option and recreates the console journal as a new application has it.
        /// 0 on success.
        pub fn uavtraj_ipopt_app_reset(app: *mut c_void) -> c_int;
        /// Removes every journal of the application: nothing it does prints (a refused option
        /// would print its refusal and documentation to standard output). 0 on success; a
        /// later [`uavtraj_ipopt_app_reset`] restores the console journal.
        pub fn uavtraj_ipopt_app_mute(app: *mut c_void) -> c_int;
        /// Sets a string option: 1 if Ipopt took it, 0 if not.
        pub fn uavtraj_ipopt_app_set_str(
            app: *mut c_void,
            keyword: *const c_char,
            value: *const c_char,
        ) -> c_int;
        /// Sets a numeric option: 1 if Ipopt took it, 0 if not.
        pub fn uavtraj_ipopt_app_set_num(
            app: *mut c_void,
            keyword: *const c_char,
            value: Number,
        ) -> c_int;
        /// Sets an integer option: 1 if Ipopt took it, 0 if not.
        pub fn uavtraj_ipopt_app_set_int(
            app: *mut c_void,
            keyword: *const c_char,
            value: Int,
        ) -> c_int;
        /// `Initialize` and `OptimizeTNLP` with the options set: an [`ApplicationReturnStatus`].
        pub fn uavtraj_ipopt_app_solve(
            app: *mut c_void,
            nlp: *const UavtrajIpoptNlp,
        ) -> ApplicationReturnStatus;
    }
}
