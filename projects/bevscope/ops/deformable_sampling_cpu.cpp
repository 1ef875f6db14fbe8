// Multi-scale deformable sampling on the CPU, forward only (inference, and
// the history BEV computed without gradient): what mmcv's
// multi_scale_deformable_attn_pytorch computes (bilinear grid_sample,
// align_corners=False, zero padding, weighted sum over levels and points),
// one output row per (query, head) accumulated in place, without the
// location, index and weight tensors of the PyTorch formulation.
#include <torch/extension.h>

#include <ATen/Parallel.h>

#include <cmath>
#include <vector>

// value: (bs, num_value, heads, dims); shapes: (levels, 2) long (h, w);
// starts: (levels,) long; locations: (B, Q, heads, levels, points, 2)
// normalised (x, y); weights: (B, Q, heads, levels, points); query_batch:
// (Q,) long with B == 1 (packed queries, query q samples value[
// query_batch[q]]) or an empty tensor (query q of batch b samples
// value[b]). Returns (B, Q, heads * dims).
torch::Tensor deformable_sampling_forward(torch::Tensor value,
                                          torch::Tensor shapes,
                                          torch::Tensor starts,
                                          torch::Tensor locations,
                                          torch::Tensor weights,
                                          torch::Tensor query_batch) {
  TORCH_CHECK(value.dim() == 4 && locations.dim() == 6 && weights.dim() == 5,
              "deformable_sampling: value (bs, num_value, heads, dims), "
              "locations (B, Q, heads, levels, points, 2), weights (B, Q, "
              "heads, levels, points)");
  TORCH_CHECK(value.scalar_type() == torch::kFloat32 &&
                  locations.scalar_type() == torch::kFloat32 &&
                  weights.scalar_type() == torch::kFloat32,
              "deformable_sampling: float32 only");
  TORCH_CHECK(value.device().is_cpu() && locations.device().is_cpu() &&
                  weights.device().is_cpu(),
              "deformable_sampling: CPU tensors only");
  value = value.contiguous();
  locations = locations.contiguous();
  weights = weights.contiguous();
  auto shapes_cpu = shapes.to(torch::kLong).contiguous();
  auto starts_cpu = starts.to(torch::kLong).contiguous();
  const int64_t bs = value.size(0), nv = value.size(1), H = value.size(2),
                D = value.size(3);
  const int64_t B = locations.size(0), Q = locations.size(1),
                L = locations.size(3), P = locations.size(4);
  TORCH_CHECK(locations.size(2) == H && locations.size(5) == 2 &&
                  weights.size(0) == B && weights.size(1) == Q &&
                  weights.size(2) == H && weights.size(3) == L &&
                  weights.size(4) == P,
              "deformable_sampling: locations and weights do not match");
  TORCH_CHECK(shapes_cpu.size(0) == L && starts_cpu.size(0) == L,
              "deformable_sampling: one shape and start per level");
  const bool packed = query_batch.numel() > 0;
  torch::Tensor qb;
  if (packed) {
    TORCH_CHECK(B == 1 && query_batch.numel() == Q,
                "deformable_sampling: packed queries need B == 1 and one "
                "batch index per query");
    qb = query_batch.to(torch::kLong).contiguous();
    const int64_t lo = qb.min().item<int64_t>(), hi = qb.max().item<int64_t>();
    TORCH_CHECK(lo >= 0 && hi < bs,
                "deformable_sampling: query_batch out of range");
  } else {
    TORCH_CHECK(B == bs, "deformable_sampling: batch of value and queries");
  }
  const int64_t* sh = shapes_cpu.data_ptr<int64_t>();
  const int64_t* st = starts_cpu.data_ptr<int64_t>();
  for (int64_t l = 0; l < L; ++l)
    TORCH_CHECK(sh[2 * l] > 0 && sh[2 * l + 1] > 0 && st[l] >= 0 &&
                    st[l] + sh[2 * l] * sh[2 * l + 1] <= nv,
                "deformable_sampling: level ", l, " outside value");
  auto out = torch::zeros({B, Q, H * D}, value.options());
  const float* vd = value.data_ptr<float>();
  const float* ld = locations.data_ptr<float>();
  const float* wd = weights.data_ptr<float>();
  const int64_t* qd = packed ? qb.data_ptr<int64_t>() : nullptr;
  float* od = out.data_ptr<float>();

  at::parallel_for(0, B * Q, 16, [&](int64_t begin, int64_t end) {
    for (int64_t bq = begin; bq < end; ++bq) {
      const int64_t vb = packed ? qd[bq % Q] : bq / Q;
      const float* vbase = vd + vb * nv * H * D;
      for (int64_t h = 0; h < H; ++h) {
        float* __restrict__ o = od + (bq * H + h) * D;
        const int64_t row = (bq * H + h) * L * P;
        for (int64_t l = 0; l < L; ++l) {
          const int64_t hl = sh[2 * l], wl = sh[2 * l + 1];
          const float* lvl = vbase + st[l] * H * D;
          for (int64_t p = 0; p < P; ++p) {
            const int64_t k = row + l * P + p;
            const float x = ld[2 * k] * wl - 0.5f;
            const float y = ld[2 * k + 1] * hl - 0.5f;
            // beyond a pixel outside the map every corner is padding
            // (false for NaN as well)
            if (!(x > -1.f && x < wl && y > -1.f && y < hl)) continue;
            const float a = wd[k];
            const float xf = std::floor(x), yf = std::floor(y);
            const int64_t x0 = static_cast<int64_t>(xf);
            const int64_t y0 = static_cast<int64_t>(yf);
            const float fx = x - xf, fy = y - yf;
            const float cw[4] = {a * (1.f - fy) * (1.f - fx),
                                 a * (1.f - fy) * fx, a * fy * (1.f - fx),
                                 a * fy * fx};
            for (int c = 0; c < 4; ++c) {
              const int64_t yy = y0 + c / 2, xx = x0 + c % 2;
              if (yy < 0 || yy >= hl || xx < 0 || xx >= wl) continue;
              const float* __restrict__ v = lvl + ((yy * wl + xx) * H + h) * D;
              const float w = cw[c];
              for (int64_t d = 0; d < D; ++d) o[d] += w * v[d];
            }
          }
        }
      }
    }
  });
  return out;
}
