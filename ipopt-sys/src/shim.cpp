// A persistent Ipopt application behind a C ABI (issue 14).
//
// Ipopt 3.11's C interface (IpStdCInterface) builds a new IpoptApplication in every
// CreateIpoptProblem, which registers every option of Ipopt (RegisterAllIpoptOptions), and tears
// it down in FreeIpoptProblem; it also copies the bounds at creation and cannot change them. This
// shim keeps one application alive across solves and hands Ipopt a TNLP whose bounds and starting
// point are read from caller-owned buffers at every solve.
//
// What a solve does mirrors IpStdCInterface.cpp of 3.11.9 step by step, so that the iterates are
// the same bit for bit:
//   * uavtraj_ipopt_app_reset puts the journalist and the options list back into the state of a
//     freshly constructed application (console journal "stdout" at J_ITERSUMMARY, J_DBG off; no
//     option set), so that no option of one solve leaks into the next;
//   * the caller then sets the solve's options (AddIpopt*Option do the same calls);
//   * uavtraj_ipopt_app_solve calls Initialize() (IpoptSolve does so at every solve: it reads
//     option_file_name, print_level, output_file, replace_bounds…) and OptimizeTNLP.
// The TNLP forwards to the C callbacks of IpStdCInterface.h with the same arguments, and answers
// get_scaling_parameters as StdInterfaceTNLP does without user scaling.
//
// No C++ exception leaves this file: every entry point catches everything and returns a status.

#include "IpIpoptApplication.hpp"
#include "IpTNLP.hpp"
#include "IpStdCInterface.h"

#include <new>

extern "C" {

/// Everything one solve reads and writes; owned by the caller, valid during the solve.
struct UavtrajIpoptNlp
{
   ::Index n;
   ::Index m;
   ::Index nele_jac;
   ::Index nele_hess;
   /// Bounds: n, n, m, m numbers (the g arrays may be null when m = 0).
   const ::Number* x_l;
   const ::Number* x_u;
   const ::Number* g_l;
   const ::Number* g_u;
   /// Starting point on entry, solution on return (n numbers).
   ::Number* x;
   /// Starting multipliers (read when Ipopt asks for them, i.e. on warm starts) and final ones.
   ::Number* z_l;
   ::Number* z_u;
   ::Number* lambda;
   /// Constraint values at the solution (m numbers; may be null when m = 0).
   ::Number* g;
   /// Objective at the solution.
   ::Number* obj;
   Eval_F_CB eval_f;
   Eval_G_CB eval_g;
   Eval_Grad_F_CB eval_grad_f;
   Eval_Jac_G_CB eval_jac_g;
   Eval_H_CB eval_h;
   Intermediate_CB intermediate;
   UserDataPtr user_data;
};

}  // extern "C"

namespace
{

class ForwardingTnlp: public Ipopt::TNLP
{
public:
   explicit ForwardingTnlp(const UavtrajIpoptNlp& p)
      : p_(p)
   { }

   bool get_nlp_info(Index& n, Index& m, Index& nnz_jac_g, Index& nnz_h_lag,
                     IndexStyleEnum& index_style)
   {
      n = p_.n;
      m = p_.m;
      nnz_jac_g = p_.nele_jac;
      nnz_h_lag = p_.nele_hess;
      index_style = C_STYLE;
      return true;
   }

   bool get_bounds_info(Index n, Number* x_l, Number* x_u, Index m, Number* g_l, Number* g_u)
   {
      for( Index i = 0; i < n; i++ )
      {
         x_l[i] = p_.x_l[i];
         x_u[i] = p_.x_u[i];
      }
      for( Index i = 0; i < m; i++ )
      {
         g_l[i] = p_.g_l[i];
         g_u[i] = p_.g_u[i];
      }
      return true;
   }

   bool get_scaling_parameters(Number& obj_scaling, bool& use_x_scaling, Index,
                               Number*, bool& use_g_scaling, Index, Number*)
   {
      obj_scaling = 1.0;
      use_x_scaling = false;
      use_g_scaling = false;
      return true;
   }

   bool get_starting_point(Index n, bool init_x, Number* x, bool init_z, Number* z_L,
                           Number* z_U, Index m, bool init_lambda, Number* lambda)
   {
      if( init_x )
      {
         for( Index i = 0; i < n; i++ )
         {
            x[i] = p_.x[i];
         }
      }
      if( init_z )
      {
         for( Index i = 0; i < n; i++ )
         {
            z_L[i] = p_.z_l[i];
            z_U[i] = p_.z_u[i];
         }
      }
      if( init_lambda )
      {
         for( Index i = 0; i < m; i++ )
         {
            lambda[i] = p_.lambda[i];
         }
      }
      return true;
   }

   bool eval_f(Index n, const Number* x, bool new_x, Number& obj_value)
   {
      return p_.eval_f(n, const_cast<Number*>(x), (Bool) new_x, &obj_value, p_.user_data) != 0;
   }

   bool eval_grad_f(Index n, const Number* x, bool new_x, Number* grad_f)
   {
      return p_.eval_grad_f(n, const_cast<Number*>(x), (Bool) new_x, grad_f, p_.user_data) != 0;
   }

   bool eval_g(Index n, const Number* x, bool new_x, Index m, Number* g)
   {
      return p_.eval_g(n, const_cast<Number*>(x), (Bool) new_x, m, g, p_.user_data) != 0;
   }

   bool eval_jac_g(Index n, const Number* x, bool new_x, Index m, Index nele_jac, Index* iRow,
                   Index* jCol, Number* values)
   {
      return p_.eval_jac_g(n, const_cast<Number*>(x), (Bool) new_x, m, nele_jac, iRow, jCol,
                           values, p_.user_data) != 0;
   }

   bool eval_h(Index n, const Number* x, bool new_x, Number obj_factor, Index m,
               const Number* lambda, bool new_lambda, Index nele_hess, Index* iRow, Index* jCol,
               Number* values)
   {
      return p_.eval_h(n, const_cast<Number*>(x), (Bool) new_x, obj_factor, m,
                       const_cast<Number*>(lambda), (Bool) new_lambda, nele_hess, iRow, jCol,
                       values, p_.user_data) != 0;
   }

   void finalize_solution(Ipopt::SolverReturn, Index n, const Number* x, const Number* z_L,
                          const Number* z_U, Index m, const Number* g, const Number* lambda,
                          Number obj_value, const Ipopt::IpoptData*, Ipopt::IpoptCalculatedQuantities*)
   {
      for( Index i = 0; i < n; i++ )
      {
         p_.x[i] = x[i];
         p_.z_l[i] = z_L[i];
         p_.z_u[i] = z_U[i];
      }
      for( Index i = 0; i < m; i++ )
      {
         p_.g[i] = g[i];
         p_.lambda[i] = lambda[i];
      }
      *p_.obj = obj_value;
   }

   bool intermediate_callback(Ipopt::AlgorithmMode mode, Index iter, Number obj_value, Number inf_pr,
                              Number inf_du, Number mu, Number d_norm,
                              Number regularization_size, Number alpha_du, Number alpha_pr,
                              Index ls_trials, const Ipopt::IpoptData*, Ipopt::IpoptCalculatedQuantities*)
   {
      if( !p_.intermediate )
      {
         return true;
      }
      return p_.intermediate((Index) mode, iter, obj_value, inf_pr, inf_du, mu, d_norm,
                             regularization_size, alpha_du, alpha_pr, ls_trials,
                             p_.user_data) != 0;
   }

private:
   UavtrajIpoptNlp p_;
};

/// The journals of a freshly constructed IpoptApplication (its constructor's console journal).
void fresh_journals(Ipopt::Journalist& jnlst)
{
   jnlst.DeleteAllJournals();
   Ipopt::SmartPtr<Ipopt::Journal> console = jnlst.AddFileJournal("console", "stdout", Ipopt::J_ITERSUMMARY);
   if( Ipopt::IsValid(console) )
   {
      console->SetPrintLevel(Ipopt::J_DBG, Ipopt::J_NONE);
   }
}

}  // namespace

extern "C" {

/// A new application (options registered once, here), or null if Ipopt threw.
void* uavtraj_ipopt_app_new(void)
{
   try
   {
      Ipopt::SmartPtr<Ipopt::IpoptApplication> app = new Ipopt::IpoptApplication();
      app->RethrowNonIpoptException(false);
      // The reference is the caller's until uavtraj_ipopt_app_free.
      Ipopt::IpoptApplication* raw = Ipopt::GetRawPtr(app);
      raw->AddRef(NULL);
      return raw;
   }
   catch( ... )
   {
      return NULL;
   }
}

/// Destroys an application (and with it the linear solver of its last solve). 0 on success.
int uavtraj_ipopt_app_free(void* app)
{
   try
   {
      Ipopt::IpoptApplication* raw = static_cast<Ipopt::IpoptApplication*>(app);
      if( raw != NULL )
      {
         raw->ReleaseRef(NULL);
         if( raw->ReferenceCount() == 0 )
         {
            delete raw;
         }
      }
      return 0;
   }
   catch( ... )
   {
      return -1;
   }
}

/// Clears every option and puts the journals back as a new application has them. 0 on success.
int uavtraj_ipopt_app_reset(void* app)
{
   try
   {
      Ipopt::IpoptApplication* raw = static_cast<Ipopt::IpoptApplication*>(app);
      raw->Options()->clear();
      fresh_journals(*raw->Jnlst());
      return 0;
   }
   catch( ... )
   {
      return -1;
   }
}

/// Removes every journal of the application, so that nothing it does prints: Ipopt's options
/// list writes a refusal, with the option's documentation, to the console journal at once,
/// before any print_level is read. 0 on success. A later uavtraj_ipopt_app_reset restores the
/// console journal.
int uavtraj_ipopt_app_mute(void* app)
{
   try
   {
      static_cast<Ipopt::IpoptApplication*>(app)->Jnlst()->DeleteAllJournals();
      return 0;
   }
   catch( ... )
   {
      return -1;
   }
}

/// Sets a string option: 1 if Ipopt took it, 0 if it refused it (or threw).
int uavtraj_ipopt_app_set_str(void* app, const char* keyword, const char* value)
{
   try
   {
      return static_cast<Ipopt::IpoptApplication*>(app)->Options()->SetStringValue(keyword, value) ? 1 : 0;
   }
   catch( ... )
   {
      return 0;
   }
}

/// Sets a numeric option: 1 if Ipopt took it, 0 if it refused it (or threw).
int uavtraj_ipopt_app_set_num(void* app, const char* keyword, double value)
{
   try
   {
      return static_cast<Ipopt::IpoptApplication*>(app)->Options()->SetNumericValue(keyword, value) ? 1 : 0;
   }
   catch( ... )
   {
      return 0;
   }
}

/// Sets an integer option: 1 if Ipopt took it, 0 if it refused it (or threw).
int uavtraj_ipopt_app_set_int(void* app, const char* keyword, int value)
{
   try
   {
      return static_cast<Ipopt::IpoptApplication*>(app)->Options()->SetIntegerValue(keyword, value) ? 1 : 0;
   }
   catch( ... )
   {
      return 0;
   }
}

/// Initializes the application with the options set and solves `nlp`: an
/// ApplicationReturnStatus.
int uavtraj_ipopt_app_solve(void* app, const UavtrajIpoptNlp* nlp)
{
   Ipopt::IpoptApplication* raw = static_cast<Ipopt::IpoptApplication*>(app);
   try
   {
      Ipopt::ApplicationReturnStatus status = raw->Initialize();
      if( status != Ipopt::Solve_Succeeded )
      {
         return (int) status;
      }
      Ipopt::SmartPtr<Ipopt::TNLP> tnlp = new ForwardingTnlp(*nlp);
      return (int) raw->OptimizeTNLP(tnlp);
   }
   catch( Ipopt::IpoptException& exc )
   {
      try
      {
         exc.ReportException(*raw->Jnlst(), Ipopt::J_ERROR);
      }
      catch( ... )
      {
      }
      return (int) Ipopt::Unrecoverable_Exception;
   }
   catch( std::bad_alloc& )
   {
      return (int) Ipopt::Insufficient_Memory;
   }
   catch( ... )
   {
      return (int) Ipopt::NonIpopt_Exception_Thrown;
   }
}

}  // extern "C"
