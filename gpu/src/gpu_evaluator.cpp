#include "gonio/gpu/gpu_evaluator.h"

#include <algorithm>
#include <cmath>
#include <unordered_map>
#include <unordered_set>

#include "gl.h"
#include "gonio/planner/samples.h"
#include "gonio_shaders.h"

namespace gonio::gpu {

namespace {

namespace gp = gonio::planner;

// std430 layouts of gain.comp.
struct GpuTexel {
  double position[4], normal[4], tangent[4], bitangent[4];
};
struct GpuView {
  double camera[4], light[4];
  std::int32_t slots[4];
  std::int32_t pad[4];  // a struct with dvec4 members aligns to 32 bytes
};
static_assert(sizeof(GpuView) == 96);

constexpr int kGainGroup = 32 * 32;  // texels per workgroup of gain.comp: 32 words
constexpr std::size_t kReachBudgetBytes = std::size_t(128) << 20;
constexpr std::size_t kPartialsBudgetBytes = std::size_t(64) << 20;

using Key = geometry::PositionKey;
using KeyHash = geometry::PositionKeyHash;
Key key_of(const Eigen::Vector3d& p) {
  return Key(p);
}

class GpuEvaluator final : public gp::Evaluator {
 public:
  GpuEvaluator(std::unique_ptr<GlContext> context, gp::PlanningSurface s, const gp::EvaluatorOptions& o)
      : context_(std::move(context)),
        s_(std::move(s)),
        o_(o),
        field_(s_.texels.size(), s_.model->parameter_count(), o.uncertainty),
        texels_(static_cast<int>(s_.texels.size())),
        words64_(geometry::texel_words(s_.texels.size())),
        words_(static_cast<int>(2 * words64_)),
        groups_((texels_ + kGainGroup - 1) / kGainGroup),
        depth_resolution_(s_.depth.resolution) {
    if (s_.model->parameter_count() != 4) throw GpuError("the GPU evaluator supports 4-parameter BRDF models");
    if (o_.objective != gp::Objective::spatially_varying)
      throw GpuError("the GPU evaluator computes the spatially varying objective only");
    if (auto why = o_.validate(); !why.empty()) throw std::invalid_argument(why);
    if (s_.beta.size() != s_.texels.size() * 4)
      throw std::invalid_argument("the surface needs one parameter vector per texel");
    name_ = "gpu (" + context_->description() + ")";
    build_programs();
    upload_surface();
    upload_state();
    const std::size_t slot_bytes = std::size_t(2) * words_ * sizeof(std::uint32_t);
    capacity_ = static_cast<int>(std::clamp<std::size_t>(kReachBudgetBytes / slot_bytes, 8, 4096));
    reach_ = make_buffer(static_cast<GLsizeiptr>(slot_bytes * capacity_), nullptr, GL_DYNAMIC_COPY);
    batch_ = static_cast<int>(std::clamp<std::size_t>(kPartialsBudgetBytes / (sizeof(double) * groups_), 1, 4096));
    partials_ = make_buffer(static_cast<GLsizeiptr>(sizeof(double)) * groups_ * batch_, nullptr, GL_DYNAMIC_COPY);
    gains_ = make_buffer(static_cast<GLsizeiptr>(sizeof(double)) * batch_, nullptr, GL_DYNAMIC_READ);
    views_ = make_buffer(static_cast<GLsizeiptr>(sizeof(GpuView)) * batch_, nullptr, GL_DYNAMIC_DRAW);
  }

  std::string name() const override { return name_; }
  const gp::UncertaintyField& field() const override { return field_; }
  std::size_t evaluations() const override { return evaluations_; }

  void evaluate(std::span<const gp::View> views, std::span<double> gains) override {
    if (views.size() != gains.size()) throw std::invalid_argument("one gain per view");
    evaluations_ += views.size();
    std::vector<std::size_t> todo;
    for (std::size_t k = 0; k < views.size(); ++k) {
      gains[k] = 0.0;
      if (gp::separation(views[k]) >= o_.min_separation) todo.push_back(k);
    }
    // Batches whose positions all fit in the reach cache at once.
    std::size_t at = 0;
    while (at < todo.size()) {
      std::unordered_set<Key, KeyHash> positions;
      std::size_t end = at;
      while (end < todo.size() && static_cast<int>(end - at) < batch_) {
        const gp::View& v = views[todo[end]];
        const bool fits = positions.size() + 2 <= static_cast<std::size_t>(capacity_);
        if (!fits) break;
        positions.insert(key_of(v.camera));
        positions.insert(key_of(v.light));
        ++end;
      }
      run_batch(views, std::span<const std::size_t>(todo.data() + at, end - at), gains);
      at = end;
    }
  }

  void rebase(std::span<const double> beta, std::span<const gp::View> committed) override {
    gp::check_parameters(*s_.model, s_.texels.size(), beta);
    s_.beta.assign(beta.begin(), beta.end());
    glNamedBufferSubData(beta_buffer_.get(), 0, static_cast<GLsizeiptr>(s_.beta.size() * sizeof(double)),
                         s_.beta.data());
    check_gl("uploading new parameters");
    field_ = gp::UncertaintyField(s_.texels.size(), s_.model->parameter_count(), o_.uncertainty);
    for (const gp::View& v : committed) commit(v);
    upload_state();
  }

  void commit(const gp::View& view) override {
    const int cam = slot_for(view.camera, {});
    const int light = slot_for(view.light, {key_of(view.camera)});
    const geometry::TexelBits seen = read_reach(cam, true), lit = read_reach(light, false);
    gp::for_each_sample(s_, view, seen, lit, std::cos(o_.uncertainty.max_angle), 0, words64_,
                        [&](std::size_t i, const double* g, double w) { field_.add_sample(i, g, w); });
    upload_state();
  }

 private:
  void build_programs() {
    depth_program_ = make_program({{GL_VERTEX_SHADER, shaders::kDepthVert}, {GL_FRAGMENT_SHADER, shaders::kDepthFrag}},
                                  "depth shaders");
    reach_program_ = make_program({{GL_COMPUTE_SHADER, shaders::kReachComp}}, "reach.comp");
    gain_program_ = make_program({{GL_COMPUTE_SHADER, shaders::kGainComp}}, "gain.comp");
    reduce_program_ = make_program({{GL_COMPUTE_SHADER, shaders::kReduceComp}}, "reduce.comp");
  }

  void upload_surface() {
    std::vector<GpuTexel> t(s_.texels.size());
    for (std::size_t i = 0; i < t.size(); ++i) {
      const auto& x = s_.texels[i];
      for (int c = 0; c < 3; ++c) {
        t[i].position[c] = x.position[c];
        t[i].normal[c] = x.normal[c];
        t[i].tangent[c] = x.tangent[c];
        t[i].bitangent[c] = x.bitangent[c];
      }
      t[i].position[3] = t[i].normal[3] = t[i].tangent[3] = t[i].bitangent[3] = 0.0;
    }
    texel_buffer_ = make_buffer(static_cast<GLsizeiptr>(t.size() * sizeof(GpuTexel)), t.data(), GL_STATIC_DRAW);
    beta_buffer_ =
        make_buffer(static_cast<GLsizeiptr>(s_.beta.size() * sizeof(double)), s_.beta.data(), GL_STATIC_DRAW);

    // The occluding mesh, or a lone triangle far behind everything where nothing occludes.
    std::vector<float> vertices;
    std::vector<std::uint32_t> indices;
    if (s_.mesh) {
      for (const auto& p : s_.mesh->positions)
        for (int c = 0; c < 3; ++c) vertices.push_back(static_cast<float>(p[c]));
      for (const auto& tri : s_.mesh->triangles)
        for (int v : tri) indices.push_back(static_cast<std::uint32_t>(v));
    }
    index_count_ = static_cast<GLsizei>(indices.size());
    GLuint vao = 0;
    glCreateVertexArrays(1, &vao);
    vao_ = VertexArray(vao);
    vertex_buffer_ =
        make_buffer(static_cast<GLsizeiptr>(vertices.size() * sizeof(float)), vertices.data(), GL_STATIC_DRAW);
    index_buffer_ =
        make_buffer(static_cast<GLsizeiptr>(indices.size() * sizeof(std::uint32_t)), indices.data(), GL_STATIC_DRAW);
    glVertexArrayVertexBuffer(vao, 0, vertex_buffer_.get(), 0, 3 * sizeof(float));
    glVertexArrayElementBuffer(vao, index_buffer_.get());
    glEnableVertexArrayAttrib(vao, 0);
    glVertexArrayAttribFormat(vao, 0, 3, GL_FLOAT, GL_FALSE, 0);
    glVertexArrayAttribBinding(vao, 0, 0);

    GLuint tex = 0, rb = 0, fb = 0;
    glCreateTextures(GL_TEXTURE_2D, 1, &tex);
    depth_texture_ = Texture(tex);
    glTextureStorage2D(tex, 1, GL_R32F, depth_resolution_, depth_resolution_);
    glTextureParameteri(tex, GL_TEXTURE_MIN_FILTER, GL_NEAREST);
    glTextureParameteri(tex, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
    glCreateRenderbuffers(1, &rb);
    depth_buffer_ = Renderbuffer(rb);
    glNamedRenderbufferStorage(rb, GL_DEPTH_COMPONENT32F, depth_resolution_, depth_resolution_);
    glCreateFramebuffers(1, &fb);
    framebuffer_ = Framebuffer(fb);
    glNamedFramebufferTexture(fb, GL_COLOR_ATTACHMENT0, tex, 0);
    glNamedFramebufferRenderbuffer(fb, GL_DEPTH_ATTACHMENT, GL_RENDERBUFFER, rb);
    if (glCheckNamedFramebufferStatus(fb, GL_FRAMEBUFFER) != GL_FRAMEBUFFER_COMPLETE)
      throw GpuError("the depth-map framebuffer is incomplete");
    check_gl("uploading the surface");
  }

  void upload_state() {
    const auto& raw = field_.raw();
    if (!state_buffer_.get()) {
      state_buffer_ = make_buffer(static_cast<GLsizeiptr>(raw.size() * sizeof(double)), raw.data(), GL_DYNAMIC_DRAW);
    } else {
      glNamedBufferSubData(state_buffer_.get(), 0, static_cast<GLsizeiptr>(raw.size() * sizeof(double)), raw.data());
      check_gl("uploading the uncertainty state");
    }
  }

  // The cache slot holding the reach of `p`, computing it if missing; never evicts `keep`.
  int slot_for(const Eigen::Vector3d& p, const std::unordered_set<Key, KeyHash>& keep) {
    const Key k = key_of(p);
    ++clock_;
    if (auto it = slots_.find(k); it != slots_.end()) {
      used_[it->second] = clock_;
      return it->second;
    }
    int slot = -1;
    if (static_cast<int>(slots_.size()) < capacity_) {
      slot = static_cast<int>(slots_.size());
      owner_.push_back(k);
      used_.push_back(clock_);
    } else {
      std::uint64_t oldest = UINT64_MAX;
      for (int s = 0; s < capacity_; ++s)
        if (used_[s] < oldest && !keep.count(owner_[s])) {
          oldest = used_[s];
          slot = s;
        }
      if (slot < 0) throw GpuError("the reach cache is too small for one batch");
      slots_.erase(owner_[slot]);
      owner_[slot] = k;
      used_[slot] = clock_;
    }
    slots_[k] = slot;
    render_reach(p, slot);
    return slot;
  }

  void render_reach(const Eigen::Vector3d& eye, int slot) {
    aim_depth_program(depth_program_, eye);
    const GLuint dp = depth_program_.get();
    glBindFramebuffer(GL_FRAMEBUFFER, framebuffer_.get());
    glViewport(0, 0, depth_resolution_, depth_resolution_);
    const float far[4] = {1e30f, 0, 0, 0};
    glClearNamedFramebufferfv(framebuffer_.get(), GL_COLOR, 0, far);
    glClearNamedFramebufferfi(framebuffer_.get(), GL_DEPTH_STENCIL, 0, 1.0f, 0);
    glEnable(GL_DEPTH_TEST);
    glDepthFunc(GL_LESS);
    glDisable(GL_CULL_FACE);
    if (index_count_ > 0) {
      glUseProgram(dp);
      glBindVertexArray(vao_.get());
      glDrawElements(GL_TRIANGLES, index_count_, GL_UNSIGNED_INT, nullptr);
    }
    glBindFramebuffer(GL_FRAMEBUFFER, 0);
    check_gl("rendering a depth map");

    const GLuint rp = reach_program_.get();
    glUseProgram(rp);
    glBindTextureUnit(0, depth_texture_.get());
    glProgramUniform1i(rp, uniform(reach_program_, "depth_map"), 0);
    glProgramUniform1i(rp, uniform(reach_program_, "texel_count"), texels_);
    glProgramUniform1i(rp, uniform(reach_program_, "words"), words_);
    glProgramUniform1i(rp, uniform(reach_program_, "slot"), slot);
    glProgramUniform3f(rp, uniform(reach_program_, "eye"), float(eye.x()), float(eye.y()), float(eye.z()));
    glProgramUniform1i(rp, uniform(reach_program_, "depth_resolution"), depth_resolution_);
    glProgramUniform1f(rp, uniform(reach_program_, "cos_max"), float(std::cos(o_.uncertainty.max_angle)));
    glProgramUniform1f(rp, uniform(reach_program_, "bias_constant"), float(s_.depth.bias_constant));
    glProgramUniform1f(rp, uniform(reach_program_, "bias_slope"), float(s_.depth.bias_slope));
    glProgramUniform1f(rp, uniform(reach_program_, "camera_tan_half"),
                       o_.camera_fov > 0 ? float(std::tan(0.5 * o_.camera_fov)) : 0.0f);
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 0, texel_buffer_.get());
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 5, reach_.get());
    glMemoryBarrier(GL_TEXTURE_FETCH_BARRIER_BIT);
    glDispatchCompute(static_cast<GLuint>((words_ + 63) / 64), 1, 1);
    glMemoryBarrier(GL_SHADER_STORAGE_BARRIER_BIT | GL_BUFFER_UPDATE_BARRIER_BIT);
    check_gl("computing a position's reach");
  }

  // Bits of the slot's `seen` (camera) or `lit` (light) words, in the CPU's layout.
  geometry::TexelBits read_reach(int slot, bool seen) {
    geometry::TexelBits bits(words64_, 0);
    const GLintptr offset = static_cast<GLintptr>((std::size_t(slot) * 2 * words_ + (seen ? words_ : 0)) * 4);
    glGetNamedBufferSubData(reach_.get(), offset, static_cast<GLsizeiptr>(words_ * 4), bits.data());
    check_gl("reading a position's reach");
    return bits;
  }

  void run_batch(std::span<const gp::View> views, std::span<const std::size_t> which, std::span<double> gains) {
    if (which.empty()) return;
    std::unordered_set<Key, KeyHash> keep;
    for (std::size_t k : which) {
      keep.insert(key_of(views[k].camera));
      keep.insert(key_of(views[k].light));
    }
    std::vector<GpuView> gv(which.size());
    for (std::size_t j = 0; j < which.size(); ++j) {
      const gp::View& v = views[which[j]];
      for (int c = 0; c < 3; ++c) {
        gv[j].camera[c] = v.camera[c];
        gv[j].light[c] = v.light[c];
      }
      gv[j].camera[3] = gv[j].light[3] = 0.0;
      gv[j].slots[0] = slot_for(v.camera, keep);
      gv[j].slots[1] = slot_for(v.light, keep);
    }
    glNamedBufferSubData(views_.get(), 0, static_cast<GLsizeiptr>(gv.size() * sizeof(GpuView)), gv.data());

    const GLuint g = gain_program_.get();
    glUseProgram(g);
    glProgramUniform1i(g, uniform(gain_program_, "texel_count"), texels_);
    glProgramUniform1i(g, uniform(gain_program_, "words"), words_);
    glProgramUniform1i(g, uniform(gain_program_, "groups"), groups_);
    glProgramUniform1i(g, uniform(gain_program_, "stride"), static_cast<GLint>(field_.stride()));
    glProgramUniform1d(g, uniform(gain_program_, "cos_max"), std::cos(o_.uncertainty.max_angle));
    glProgramUniform1d(g, uniform(gain_program_, "cut"), 1.0 / o_.uncertainty.inf);
    glProgramUniform1i(g, uniform(gain_program_, "norm_two"), o_.uncertainty.norm == gp::CovarianceNorm::two);
    double level[5], scale[5];
    for (int k = 0; k <= 4; ++k) {
      level[k] = gp::continuation_level(k, 4, o_.uncertainty);
      scale[k] = gp::continuation_scale(k, 4, o_.uncertainty);
    }
    glProgramUniform1dv(g, uniform(gain_program_, "level"), 5, level);
    glProgramUniform1dv(g, uniform(gain_program_, "scale"), 5, scale);
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 0, texel_buffer_.get());
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 1, beta_buffer_.get());
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 2, state_buffer_.get());
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 3, views_.get());
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 4, partials_.get());
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 5, reach_.get());
    glMemoryBarrier(GL_SHADER_STORAGE_BARRIER_BIT);
    glDispatchCompute(static_cast<GLuint>(groups_), static_cast<GLuint>(which.size()), 1);
    glMemoryBarrier(GL_SHADER_STORAGE_BARRIER_BIT);

    const GLuint r = reduce_program_.get();
    glUseProgram(r);
    glProgramUniform1i(r, uniform(reduce_program_, "groups"), groups_);
    glProgramUniform1i(r, uniform(reduce_program_, "count"), static_cast<GLint>(which.size()));
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 6, gains_.get());
    glDispatchCompute(static_cast<GLuint>((which.size() + 63) / 64), 1, 1);
    glMemoryBarrier(GL_BUFFER_UPDATE_BARRIER_BIT);
    std::vector<double> out(which.size());
    glGetNamedBufferSubData(gains_.get(), 0, static_cast<GLsizeiptr>(out.size() * sizeof(double)), out.data());
    check_gl("evaluating candidates");
    for (std::size_t j = 0; j < which.size(); ++j) gains[which[j]] = out[j];
  }

  std::unique_ptr<GlContext> context_;
  gp::PlanningSurface s_;
  gp::EvaluatorOptions o_;
  gp::UncertaintyField field_;  // the committed state; the GPU holds a copy
  int texels_;
  std::size_t words64_;
  int words_, groups_, depth_resolution_;
  int capacity_ = 0, batch_ = 0;
  std::string name_;
  std::size_t evaluations_ = 0;
  Program depth_program_, reach_program_, gain_program_, reduce_program_;
  Buffer texel_buffer_, beta_buffer_, state_buffer_, reach_, partials_, gains_, views_;
  Buffer vertex_buffer_, index_buffer_;
  VertexArray vao_;
  GLsizei index_count_ = 0;
  Texture depth_texture_;
  Renderbuffer depth_buffer_;
  Framebuffer framebuffer_;
  std::unordered_map<Key, int, KeyHash> slots_;
  std::vector<Key> owner_;
  std::vector<std::uint64_t> used_;
  std::uint64_t clock_ = 0;
};

}  // namespace

std::unique_ptr<planner::Evaluator> make_gpu_evaluator(planner::PlanningSurface surface,
                                                       const planner::EvaluatorOptions& options) {
  if (!surface.model) throw std::invalid_argument("incomplete planning surface");
  return std::make_unique<GpuEvaluator>(GlContext::create(), std::move(surface), options);
}

std::unique_ptr<planner::Evaluator> make_evaluator(planner::EvaluatorKind kind, planner::PlanningSurface surface,
                                                   const planner::EvaluatorOptions& options, std::string* note) {
  if (kind == planner::EvaluatorKind::cpu) {
    if (note) *note = "cpu";
    return planner::make_cpu_evaluator(std::move(surface), options);
  }
  if (kind == planner::EvaluatorKind::gpu) {
    auto e = make_gpu_evaluator(std::move(surface), options);
    if (note) *note = e->name();
    return e;
  }
  {
    std::string why;
    try {
      auto context = GlContext::create();
      if (!context->software()) {
        auto e = std::make_unique<GpuEvaluator>(std::move(context), surface, options);
        if (note) *note = e->name();
        return e;
      }
      why = "only a software rasteriser, " + context->description();
    } catch (const GpuError& e) {
      why = e.what();
    }
    if (note) *note = "cpu (no GPU: " + why + ")";
    return planner::make_cpu_evaluator(std::move(surface), options);
  }
}

}  // namespace gonio::gpu
