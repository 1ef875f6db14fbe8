// The Python module of BEVScope's CPU kernels (projects/bevscope/ops).
#include <torch/extension.h>

#include <vector>

std::vector<torch::Tensor> photometric_forward(torch::Tensor x,
                                               torch::Tensor y, double alpha,
                                               double c1, double c2,
                                               bool need_grad);
torch::Tensor photometric_backward(torch::Tensor grad, torch::Tensor x,
                                   torch::Tensor y, torch::Tensor factors,
                                   double alpha);
torch::Tensor deformable_sampling_forward(torch::Tensor value,
                                          torch::Tensor shapes,
                                          torch::Tensor starts,
                                          torch::Tensor locations,
                                          torch::Tensor weights,
                                          torch::Tensor query_batch);

PYBIND11_MODULE(TORCH_EXTENSION_NAME, m) {
  m.def("photometric_forward", &photometric_forward,
        "Fused photometric error (SSIM + L1, channel mean), CPU");
  m.def("photometric_backward", &photometric_backward,
        "Gradient of the fused photometric error with respect to x, CPU");
  m.def("deformable_sampling_forward", &deformable_sampling_forward,
        "Multi-scale deformable sampling, forward, CPU");
}
