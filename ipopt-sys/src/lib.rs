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
