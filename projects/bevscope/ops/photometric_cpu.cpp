// Fused photometric error on the CPU: SSIM (3x3 box window, reflection
// padding by one), L1 and their channel mean in one pass over the image,
// with its backward (the gradient of the warped images only).
//
//   pe = mean_c( alpha * clamp((1 - SSIM_c) / 2, 0, 1)
//              + (1 - alpha) * |x_c - y_c| )
//
// x: (P, S, C, H, W) images that need a gradient (warped sources); y:
// (P, Sy, C, H, W) with Sy == S or 1 (one target for all sources), without
// gradient. Window statistics are centred (mean first, then the mean squared
// deviations), in float32 like PyTorch's formulation.
//
// With mu, var, cov of a window and A = 2 mu_x mu_y + c1, B = 2 cov + c2,
// C = mu_x^2 + mu_y^2 + c1, D = var_x + var_y + c2, SSIM = A B / (C D) and
// for each pixel k of the window
//   dSSIM / dx_k = alpha_w + beta_w x_k + gamma_w y_k,
//   alpha_w = 2/9 (mu_y (B - A) / (C D) - mu_x (S / C - S / D)),
//   beta_w = -2/9 S / D,  gamma_w = 2/9 A / (C D)
// (no division by A or B, which may vanish). The forward saves the three
// per-window factors, already multiplied by the clamp's mask and by
// -alpha / (2 C); the backward sums them over the windows that hold each
// pixel, a reflected pixel as often as the padding repeats it.
#include <torch/extension.h>

#include <ATen/Parallel.h>

#include <algorithm>
#include <cmath>
#include <vector>

namespace {

// Index of padded position i (-1 .. n) in a dim of n >= 2, by reflection.
inline int64_t reflect(int64_t i, int64_t n) {
  return i < 0 ? -i : (i >= n ? 2 * (n - 1) - i : i);
}

// How many times the window centred at r holds position i (0, 1 or 2).
inline int multiplicity(int64_t i, int64_t r, int64_t n) {
  int count = 0;
  for (int64_t k = -1; k <= 1; ++k) count += reflect(r + k, n) == i;
  return count;
}

// Row v of a (H, W) plane, reflection-padded by one column each side.
inline void padded_row(const float* plane, int64_t v, int64_t w,
                       float* out) {
  const float* row = plane + v * w;
  out[0] = row[1];
  for (int64_t j = 0; j < w; ++j) out[j + 1] = row[j];
  out[w + 1] = row[w - 2];
}

// The windows of one row: three padded rows of x and of y (W + 2 each) give
// pe and SSIM (added to, channel mean) and, where fa is not null, the three
// gradient factors of each window.
template <bool kGrad>
inline void window_row_impl(float* const* bx, float* const* by, int64_t w,
                            float a, float k1, float k2, float inv_c,
                            float* __restrict__ pe, float* __restrict__ ssim,
                            float* __restrict__ fa, float* __restrict__ fb,
                            float* __restrict__ fc) {
  const float ninth = 1.0f / 9.0f, two_ninths = 2.0f / 9.0f;
  const float scale = -0.5f * a * inv_c;  // d pe / d SSIM_c
  const float* __restrict__ x0 = bx[0];
  const float* __restrict__ x1 = bx[1];
  const float* __restrict__ x2 = bx[2];
  const float* __restrict__ y0 = by[0];
  const float* __restrict__ y1 = by[1];
  const float* __restrict__ y2 = by[2];
  for (int64_t j = 0; j < w; ++j) {
    const float xs[9] = {x0[j], x0[j + 1], x0[j + 2], x1[j], x1[j + 1],
                         x1[j + 2], x2[j], x2[j + 1], x2[j + 2]};
    const float ys[9] = {y0[j], y0[j + 1], y0[j + 2], y1[j], y1[j + 1],
                         y1[j + 2], y2[j], y2[j + 1], y2[j + 2]};
    float sx = 0.f, sy = 0.f;
    for (int k = 0; k < 9; ++k) {
      sx += xs[k];
      sy += ys[k];
    }
    const float mx = sx * ninth, my = sy * ninth;
    float vx = 0.f, vy = 0.f, cxy = 0.f;
    for (int k = 0; k < 9; ++k) {
      const float dx = xs[k] - mx, dy = ys[k] - my;
      vx += dx * dx;
      vy += dy * dy;
      cxy += dx * dy;
    }
    vx *= ninth;
    vy *= ninth;
    cxy *= ninth;
    const float A = 2.f * mx * my + k1, B = 2.f * cxy + k2;
    const float Cc = mx * mx + my * my + k1, D = vx + vy + k2;
    // a division, not a product with 1 / (C D): identical windows (A == C,
    // B == D) give exactly 1, as torch's formulation does
    const float cd = Cc * D;
    const float sim = (A * B) / cd;
    const float inv_cd = 1.f / cd;
    const float dssim = (1.f - sim) * 0.5f;
    const float clamped = std::min(std::max(dssim, 0.f), 1.f);
    const float l1 = std::fabs(xs[4] - ys[4]);
    pe[j] += (a * clamped + (1.f - a) * l1) * inv_c;
    ssim[j] += sim * inv_c;
    if (kGrad) {
      // torch.clamp passes the gradient on [min, max], ends included
      const float k = scale * ((dssim >= 0.f) & (dssim <= 1.f));
      const float lum = (B - A) * inv_cd;
      const float con = sim / Cc - sim / D;
      fa[j] = k * two_ninths * (my * lum - mx * con);
      fb[j] = -k * two_ninths * sim / D;
      fc[j] = k * two_ninths * A * inv_cd;
    }
  }
}

inline void window_row(float* const* bx, float* const* by, int64_t w, float a,
                       float k1, float k2, float inv_c, float* pe,
                       float* ssim, float* fa, float* fb, float* fc) {
  if (fa != nullptr)
    window_row_impl<true>(bx, by, w, a, k1, k2, inv_c, pe, ssim, fa, fb, fc);
  else
    window_row_impl<false>(bx, by, w, a, k1, k2, inv_c, pe, ssim, fa, fb,
                           fc);
}

void check_inputs(const torch::Tensor& x, const torch::Tensor& y) {
  TORCH_CHECK(x.dim() == 5 && y.dim() == 5,
              "photometric_error: x and y must be (P, S, C, H, W)");
  TORCH_CHECK(x.scalar_type() == torch::kFloat32 &&
                  y.scalar_type() == torch::kFloat32,
              "photometric_error: float32 only");
  TORCH_CHECK(x.device().is_cpu() && y.device().is_cpu(),
              "photometric_error: CPU tensors only");
  TORCH_CHECK(x.is_contiguous() && y.is_contiguous(),
              "photometric_error: contiguous tensors only");
  TORCH_CHECK(y.size(0) == x.size(0) &&
                  (y.size(1) == x.size(1) || y.size(1) == 1) &&
                  y.size(2) == x.size(2) && y.size(3) == x.size(3) &&
                  y.size(4) == x.size(4),
              "photometric_error: y must be x's shape or broadcast over S");
  TORCH_CHECK(x.size(3) >= 2 && x.size(4) >= 2,
              "photometric_error: reflection padding needs H, W >= 2");
}

}  // namespace

// Returns pe and the SSIM channel mean, (P, S, 1, H, W), and with
// need_grad the factors (3, P, S, C, H, W) for the backward.
std::vector<torch::Tensor> photometric_forward(torch::Tensor x,
                                               torch::Tensor y, double alpha,
                                               double c1, double c2,
                                               bool need_grad) {
  check_inputs(x, y);
  const int64_t P = x.size(0), S = x.size(1), C = x.size(2), H = x.size(3),
                W = x.size(4);
  const int64_t Sy = y.size(1), plane = H * W;
  auto pe = torch::zeros({P, S, 1, H, W}, x.options());
  auto ssim = torch::zeros({P, S, 1, H, W}, x.options());
  torch::Tensor factors;
  if (need_grad) factors = torch::empty({3, P, S, C, H, W}, x.options());
  const float* xd = x.data_ptr<float>();
  const float* yd = y.data_ptr<float>();
  float* ped = pe.data_ptr<float>();
  float* ssd = ssim.data_ptr<float>();
  float* fd = need_grad ? factors.data_ptr<float>() : nullptr;
  const int64_t fstride = P * S * C * plane;
  const float a = alpha, k1 = c1, k2 = c2, inv_c = 1.0f / C;

  at::parallel_for(0, P * S * H, 1, [&](int64_t begin, int64_t end) {
    std::vector<float> buf(6 * (W + 2));
    float* bx[3] = {buf.data(), buf.data() + (W + 2),
                    buf.data() + 2 * (W + 2)};
    float* by[3] = {buf.data() + 3 * (W + 2), buf.data() + 4 * (W + 2),
                    buf.data() + 5 * (W + 2)};
    for (int64_t task = begin; task < end; ++task) {
      const int64_t ps = task / H, v = task % H;
      const int64_t p = ps / S, s = ps % S;
      float* pe_row = ped + ps * plane + v * W;
      float* ss_row = ssd + ps * plane + v * W;
      for (int64_t c = 0; c < C; ++c) {
        const float* xp = xd + (ps * C + c) * plane;
        const float* yp =
            yd + ((p * Sy + (Sy == 1 ? 0 : s)) * C + c) * plane;
        for (int k = 0; k < 3; ++k) {
          padded_row(xp, reflect(v + k - 1, H), W, bx[k]);
          padded_row(yp, reflect(v + k - 1, H), W, by[k]);
        }
        const int64_t off = (ps * C + c) * plane + v * W;
        window_row(bx, by, W, a, k1, k2, inv_c, pe_row, ss_row,
                   fd == nullptr ? nullptr : fd + off,
                   fd == nullptr ? nullptr : fd + fstride + off,
                   fd == nullptr ? nullptr : fd + 2 * fstride + off);
      }
    }
  });
  std::vector<torch::Tensor> out = {pe, ssim};
  if (need_grad) out.push_back(factors);
  return out;
}

// Gradient of pe with respect to x, (P, S, C, H, W).
torch::Tensor photometric_backward(torch::Tensor grad, torch::Tensor x,
                                   torch::Tensor y, torch::Tensor factors,
                                   double alpha) {
  check_inputs(x, y);
  grad = grad.contiguous();
  factors = factors.contiguous();
  const int64_t P = x.size(0), S = x.size(1), C = x.size(2), H = x.size(3),
                W = x.size(4);
  const int64_t Sy = y.size(1), plane = H * W;
  TORCH_CHECK(grad.numel() == P * S * plane,
              "photometric_backward: grad must be (P, S, 1, H, W)");
  auto gx = torch::empty_like(x);
  const float* gd = grad.data_ptr<float>();
  const float* xd = x.data_ptr<float>();
  const float* yd = y.data_ptr<float>();
  const float* fd = factors.data_ptr<float>();
  float* out = gx.data_ptr<float>();
  const int64_t fstride = P * S * C * plane;
  const float l1_scale = (1.0f - static_cast<float>(alpha)) / C;

  // one (p, s, c) plane per task: the horizontal window sums of the three
  // products grad * factor for every row, then the vertical ones
  at::parallel_for(0, P * S * C, 1, [&](int64_t begin, int64_t end) {
    std::vector<float> rows(3 * plane);
    std::vector<float> prod(3 * W);
    for (int64_t task = begin; task < end; ++task) {
      const int64_t ps = task / C, c = task % C;
      const int64_t p = ps / S, s = ps % S;
      const int64_t base = task * plane;
      const float* g = gd + ps * plane;
      for (int64_t r = 0; r < H; ++r) {
        for (int f = 0; f < 3; ++f) {
          const float* fr = fd + f * fstride + base + r * W;
          float* pr = prod.data() + f * W;
          for (int64_t j = 0; j < W; ++j) pr[j] = g[r * W + j] * fr[j];
          float* hr = rows.data() + f * plane + r * W;
          for (int64_t j = 1; j + 1 < W; ++j)
            hr[j] = pr[j - 1] + pr[j] + pr[j + 1];
          for (int64_t j : {int64_t(0), int64_t(1), W - 2, W - 1}) {
            if (j < 0 || j >= W) continue;
            float acc = 0.f;
            for (int64_t q = j - 1; q <= j + 1; ++q)
              if (q >= 0 && q < W) acc += multiplicity(j, q, W) * pr[q];
            hr[j] = acc;
          }
        }
      }
      const float* xp = xd + base;
      const float* yp = yd + ((p * Sy + (Sy == 1 ? 0 : s)) * C + c) * plane;
      for (int64_t v = 0; v < H; ++v) {
        float* o = out + base + v * W;
        for (int64_t j = 0; j < W; ++j) o[j] = 0.f;
        for (int64_t r = v - 1; r <= v + 1; ++r) {
          if (r < 0 || r >= H) continue;
          const float m = multiplicity(v, r, H);
          const float* ha = rows.data() + r * W;
          const float* hb = rows.data() + plane + r * W;
          const float* hc = rows.data() + 2 * plane + r * W;
          const float* xr = xp + v * W;
          const float* yr = yp + v * W;
          for (int64_t j = 0; j < W; ++j)
            o[j] += m * (ha[j] + xr[j] * hb[j] + yr[j] * hc[j]);
        }
        const float* xr = xp + v * W;
        const float* yr = yp + v * W;
        const float* gr = g + v * W;
        for (int64_t j = 0; j < W; ++j) {
          const float d = xr[j] - yr[j];
          const float sign = (d > 0.f) - (d < 0.f);
          o[j] += gr[j] * l1_scale * sign;
        }
      }
    }
  });
  return gx;
}
