// The workspace layout's checks (every region inside ws / iw, every count consistent) and
// the tick's assembly over a checked layout (assemble_core: frame rows, CoM rows, posture,
// the Gram matrix H = W'W, c = W'r and the velocity box; kernels.hpp does the arithmetic).
#include "layout.hpp"

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include <cstdint>
#include <string>

#include "args.hpp"
#include "kernels.hpp"
#include "tick.hpp"

namespace nb = nanobind;

namespace qpik {

using args::Arr;
using args::CArr;
using args::CIdx;
using args::expect;

void check_indices(const int64_t* idx, int64_t n, int64_t lo, int64_t hi, const char* name) {
  for (int64_t i = 0; i < n; ++i)
    if (idx[i] < lo || idx[i] >= hi)
      bad(std::string(name) + "[" + std::to_string(i) + "] = " + std::to_string(idx[i]) +
          " out of range [" + std::to_string(lo) + ", " + std::to_string(hi) + ")");
}

Layout check_layout(const Arr& ws, const CIdx& iw, const CIdx& lay) {
  if (static_cast<int64_t>(lay.shape(0)) != L_SIZE)
    bad("lay has " + std::to_string(lay.shape(0)) + " slots, expected " +
        std::to_string(L_SIZE) + " (qpik/ik/qp/workspace.py and src/native/tick.hpp disagree)");
  if (ws.ndim() != 1) bad("ws must be 1-D");
  const int64_t* L = lay.data();
  Layout o{L[L_NV], L[L_K], L[L_NB], L[L_NF], L[L_MODE], L[L_NFREE], L[L_NCOM], L[L_COMROW], L};
  if (o.nv < 1 || o.k < 0 || o.nf < 0 || o.nfree < 0 || o.nb < o.nv)
    bad("lay: bad counts (nv=" + std::to_string(o.nv) + ", k=" + std::to_string(o.k) +
        ", nb=" + std::to_string(o.nb) + ", nf=" + std::to_string(o.nf) + ")");
  if (o.mode < 0 || o.mode > 2) bad("lay: posture mode must be 0, 1 or 2");
  if (o.ncom != 0 && o.ncom != 1) bad("lay: the CoM count must be 0 or 1");
  if (6 * o.nf > o.k) bad("lay: the frame rows do not fit in W");
  if (o.ncom && (o.comrow < 0 || o.comrow + 3 > o.k)) bad("lay: the CoM rows do not fit in W");
  if (6 * o.nfree > o.nb - o.nv) bad("lay: the floating-base rows do not fit in upper/lower");
  const int64_t nv = o.nv, nf = o.nf;
  const int64_t pe = o.mode ? nv : 0;
  const struct {
    int slot;
    int64_t size;
  } regions[] = {
      {L_W, o.k * nv},   {L_R, o.k},          {L_UP, o.nb},        {L_LO, o.nb},
      {L_E, 6 * nf},     {L_CE, 3 * o.ncom},  {L_PE, pe},          {L_H, nv * nv},
      {L_C, nv},         {L_DADD, nv},        {L_CADD, nv},        {L_COEF, nv},
      {L_MASK, nv},      {L_D2P, nv},         {L_CPOST, nv},       {L_HI, nv},
      {L_LOW, nv},       {L_PGAIN, nv},       {L_VMAX, nv},        {L_TGT, 7 * nf},
      {L_COST, 6 * nf},  {L_GL, 2 * nf},      {L_CIN, 8 * o.ncom}, {L_JAC, 6 * nf * nv},
      {L_SRD, 4 * nf},
      {L_G, (o.nb - nv) * nv},
  };
  const int64_t size = static_cast<int64_t>(ws.shape(0));
  for (const auto& r : regions)
    if (L[r.slot] < 0 || L[r.slot] + r.size > size)
      bad("lay: region " + std::to_string(r.slot) + " [" + std::to_string(L[r.slot]) + ", +" +
          std::to_string(r.size) + ") outside ws (" + std::to_string(size) + ")");
  const int64_t isize = static_cast<int64_t>(iw.shape(0));
  if (L[L_IDS] < 0 || L[L_IDS] + nf > isize || L[L_QADR] < 0 || L[L_QADR] + nv > isize ||
      L[L_FB] < 0 || L[L_FB] + 2 * o.nfree > isize)
    bad("lay: an index region lies outside iw (" + std::to_string(isize) + ")");
  return o;
}

nb::tuple assemble_checked(const Layout& o, Arr& ws, const CIdx& iw, const CArr& xmat,
                           const CArr& xpos, const CArr& qpos, const CArr& q_target,
                           const CArr& body_xmat, const CArr& subtree_com, double scale,
                           double mu_extra, double post_lm) {
  const int64_t nv = o.nv, nf = o.nf, nfree = o.nfree;
  const int64_t* L = o.lay;
  const int64_t* I = iw.data();
  expect(qpos, "qpos", {-1});
  if (nf) {
    expect(xmat, "xmat", {-1, 9});
    expect(xpos, "xpos", {static_cast<int64_t>(xmat.shape(0)), 3});
    check_indices(I + L[L_IDS], nf, 0, static_cast<int64_t>(xmat.shape(0)), "frame ids");
  }
  if (o.ncom) {
    expect(subtree_com, "subtree_com", {-1, 3});
    if (subtree_com.shape(0) < 2) bad("subtree_com needs the row of body 1");
  }
  if (o.mode == POSTURE_PLAIN) {
    if (len(qpos) < nv) bad("qpos is shorter than nv");
    expect(q_target, "q_target", {-1});
    if (len(q_target) < nv) bad("q_target is shorter than nv");
  }
  const double* hi = ws.data() + L[L_HI];
  const double* lo = ws.data() + L[L_LOW];
  const int64_t* qadr = I + L[L_QADR];
  const int64_t nq = len(qpos);
  for (int64_t i = 0; i < nv; ++i)
    if (!(hi[i] == kern::kInf && lo[i] == -kern::kInf) && (qadr[i] < 0 || qadr[i] >= nq))
      bad("qpos address of dof " + std::to_string(i) + " out of range");
  if (nfree) {
    expect(body_xmat, "body_xmat", {-1, 9});
    check_indices(I + L[L_FB], nfree, 0, static_cast<int64_t>(body_xmat.shape(0)),
                  "floating-base bodies");
    check_indices(I + L[L_FB] + nfree, nfree, 0, nv - 2, "floating-base first dofs");
  }
  double mu, c_norm2, margin;
  {
    nb::gil_scoped_release nogil;
    Scratch scratch;
    NoTimer none;
    assemble_core(ws.data(), I, L, xmat.data(), xpos.data(), qpos.data(), nq, q_target.data(),
                  body_xmat.data(), subtree_com.data(), scale, mu_extra, post_lm,
                  scratch.get(nv), &mu, &c_norm2, &margin, none);
  }
  return nb::make_tuple(mu, c_norm2, margin);
}

template <class Timer>
void assemble_core(double* ws, const int64_t* I, const int64_t* L, const double* xmat,
                   const double* xpos, const double* qpos, int64_t nq, const double* q_target,
                   const double* body_xmat, const double* subtree_com, double scale,
                   double mu_extra, double post_lm, double* jb, double* mu_out,
                   double* c_norm2_out, double* margin_out, Timer& timer) {
  const int64_t nv = L[L_NV], k = L[L_K], nb = L[L_NB], nf = L[L_NF];
  (void)nb;
  double* W = ws + L[L_W];
  double* r = ws + L[L_R];
  double mu = mu_extra;
  if (nf) {
    double srd_total = 0.0;
    mu += kern::frame_rows(xmat, xpos, I + L[L_IDS], nf, ws + L[L_TGT], ws + L[L_JAC],
                           ws + L[L_COST], ws + L[L_GL], scale, W, r, ws + L[L_E], nv, jb,
                           ws + L[L_SRD], &srd_total);
    mu += srd_total;
  }
  if (L[L_NCOM]) {
    const int64_t o = L[L_COMROW];
    const double* cin = ws + L[L_CIN];
    double* ce = ws + L[L_CE];
    for (int i = 0; i < 3; ++i) ce[i] = subtree_com[3 + i] - cin[i];
    const double ss = kern::scale_rows(W + o * nv, r + o, ce, cin + 3, cin[6] * scale, 3, nv);
    mu += cin[7] * ss / (scale * scale);
  }
  double* H = ws + L[L_H];
  double* c = ws + L[L_C];
  const double* d_add = ws + L[L_DADD];
  const double* c_add = ws + L[L_CADD];
  const int64_t mode = L[L_MODE];
  const double* d2p = ws + L[L_D2P];
  double* c_post = ws + L[L_CPOST];
  if (mode) {
    double* pe = ws + L[L_PE];
    const double* coef = ws + L[L_COEF];
    double ss;
    if (mode == POSTURE_PLAIN)
      ss = kern::posture_diag_plain(qpos, q_target, pe, d2p, coef, c_post, nv);
    else
      ss = kern::posture_diag(pe, ws + L[L_MASK], d2p, coef, c_post, nv);
    mu += post_lm * ss;
  }
  timer.lap(S_ROWS);
  kern::gram(W, r, k, nv, H, c);
  double c_norm2 = 0.0;
  for (int64_t i = 0; i < nv; ++i) {
    double ci = c[i] + c_add[i];
    if (mode) {
      H[i * nv + i] += d_add[i] + d2p[i] + mu;
      ci += c_post[i];
    } else {
      H[i * nv + i] += d_add[i] + mu;
    }
    c[i] = ci;
    c_norm2 += ci * ci;
  }
  timer.lap(S_GRAM);
  double* upper = ws + L[L_UP];
  double* lower = ws + L[L_LO];
  const double margin =
      kern::box_bounds(qpos, nq, I + L[L_QADR], ws + L[L_HI], ws + L[L_LOW], ws + L[L_PGAIN],
                       ws + L[L_VMAX], scale, upper, lower, nv);
  const int64_t nfree = L[L_NFREE];
  if (nfree) kern::free_rows(body_xmat, I + L[L_FB], I + L[L_FB] + nfree, nfree, ws + L[L_G], nv);
  timer.lap(S_BOUNDS);
  *mu_out = mu;
  *c_norm2_out = c_norm2;
  *margin_out = margin;
}

template void assemble_core<NoTimer>(double*, const int64_t*, const int64_t*, const double*,
                                     const double*, const double*, int64_t, const double*,
                                     const double*, const double*, double, double, double,
                                     double*, double*, double*, double*, NoTimer&);
template void assemble_core<StageTimer>(double*, const int64_t*, const int64_t*,
                                        const double*, const double*, const double*, int64_t,
                                        const double*, const double*, const double*, double,
                                        double, double, double*, double*, double*, double*,
                                        StageTimer&);

}  // namespace qpik
