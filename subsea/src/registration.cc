#include "fls/subsea/registration.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <opencv2/imgproc.hpp>
#include <vector>

namespace fls::subsea {
namespace {

// Marks a shift of the surface that was not evaluated (too little overlap, flat data).
constexpr float kInvalid = -1e30f;
// Below this (in normalised units squared per cell) a side of the overlap is flat.
constexpr double kMinVariancePerCell = 1e-6;
// Width of the Gaussian the phase-correlation peak is shaped into.
constexpr double kPhaseSigmaCells = 1.0;

std::string Format(const char* fmt, double a, double b) {
  char buf[160];
  std::snprintf(buf, sizeof(buf), fmt, a, b);
  return buf;
}

// Checks the size conventions; empty string when they hold.
std::string CheckInputs(const cv::Mat& mosaic_values, const cv::Mat& mosaic_alpha,
                        const cv::Mat& frame_values, const cv::Mat& frame_mask, int r) {
  if (r < 1) return "search_radius_cells must be >= 1";
  if (frame_values.empty() || frame_values.type() != CV_8UC1 || mosaic_values.type() != CV_8UC1)
    return "frame and mosaic values must be non-empty CV_8UC1";
  if (frame_mask.size() != frame_values.size() || frame_mask.type() != CV_8UC1)
    return "frame mask must be CV_8UC1 of the frame's size";
  if (mosaic_alpha.size() != mosaic_values.size() || mosaic_alpha.type() != CV_8UC1)
    return "mosaic alpha must be CV_8UC1 of the mosaic's size";
  if (mosaic_values.rows != frame_values.rows + 2 * r ||
      mosaic_values.cols != frame_values.cols + 2 * r)
    return "mosaic patch must be the frame's size plus 2 * search_radius_cells";
  return {};
}

// The Gaussian kernel side used for `sigma_cells`: +-3 sigma (OpenCV's default for float images
// is +-4 sigma; the tail beyond 3 sigma holds 0.3 % of the weight and a third of the cost).
int KernelSide(double sigma_cells) {
  return 2 * static_cast<int>(std::ceil(3.0 * sigma_cells)) + 1;
}

// What a Gaussian blur (zero outside, as BORDER_CONSTANT) of a field of ones gives along an axis
// of `n` cells: for each cell, the kernel's weight that falls inside [0, n).
std::vector<float> OnesBlurred(int n, const cv::Mat& kernel) {
  const int half = kernel.rows / 2;
  std::vector<float> out(n);
  for (int i = 0; i < n; ++i) {
    double sum = 0;
    for (int k = -half; k <= half; ++k) {
      if (i + k >= 0 && i + k < n) sum += kernel.at<double>(k + half);
    }
    out[i] = static_cast<float>(sum);
  }
  return out;
}

// The Gaussian mean of `v` (CV_32F, zero outside the 0/1 weights `w`) over the weighted cells
// only, so the data's border is not darkened. `w_full`: every weight is 1, so the blurred weights
// are the outer product of two 1-D profiles (exact, and much cheaper than a second blur).
cv::Mat MaskedMean(const cv::Mat& v, const cv::Mat& w, double sigma_cells, bool w_full) {
  const int side = KernelSide(sigma_cells);
  cv::Mat blurred_v, blurred_w, mean;
  cv::GaussianBlur(v, blurred_v, cv::Size(side, side), sigma_cells, sigma_cells,
                   cv::BORDER_CONSTANT);
  if (w_full) {
    const cv::Mat kernel = cv::getGaussianKernel(side, sigma_cells, CV_64F);
    const std::vector<float> rows = OnesBlurred(v.rows, kernel), cols = OnesBlurred(v.cols, kernel);
    mean.create(v.size(), CV_32F);
    for (int y = 0; y < v.rows; ++y) {
      const float* in = blurred_v.ptr<float>(y);
      float* out = mean.ptr<float>(y);
      const float ry = rows[y];
      for (int x = 0; x < v.cols; ++x) out[x] = in[x] / std::max(ry * cols[x], 1e-6f);
    }
    return mean;
  }
  cv::GaussianBlur(w, blurred_w, cv::Size(side, side), sigma_cells, sigma_cells,
                   cv::BORDER_CONSTANT);
  cv::divide(blurred_v, cv::max(blurred_w, 1e-6), mean);
  return mean;
}

// `values` (CV_8UC1) minus its local mean: a Gaussian of `sigma_cells` normalised over the
// non-zero cells of `mask` (so the data's border is not darkened), as CV_32F; 0 outside the mask.
// Removes what varies slowly (the beam pattern's range profile, gain changes between pings),
// which would otherwise pull the correlation peak along the gradient.
cv::Mat BandPassed(const cv::Mat& values, const cv::Mat& mask, double sigma_cells,
                   double smooth_sigma_cells) {
  cv::Mat v, w;
  values.convertTo(v, CV_32F);
  const bool full = cv::countNonZero(mask) == static_cast<int>(mask.total());
  if (full) {
    // Every cell holds data: no weights to apply.
    if (smooth_sigma_cells > 0) v = MaskedMean(v, w, smooth_sigma_cells, true);
    return v - MaskedMean(v, w, sigma_cells, true);
  }
  cv::threshold(mask, w, 0, 1, cv::THRESH_BINARY);
  w.convertTo(w, CV_32F);
  v = v.mul(w);
  // Speckle first, by a masked blur of the same kind.
  if (smooth_sigma_cells > 0) v = MaskedMean(v, w, smooth_sigma_cells, false).mul(w);
  cv::Mat out = v - MaskedMean(v, w, sigma_cells, false);
  return out.mul(w);
}

// `values` as float, (v - mean) / std over `mask`, 0 outside; `mask01` gets the mask as 0/1.
// Normalising keeps the float correlation sums well conditioned. `clip` > 0 limits the normalised
// values to [-clip, clip]: a robust correlation in which a few strong features (highlights,
// shadows, which change with the viewing geometry) weigh no more than the texture around them.
cv::Mat Normalised(const cv::Mat& values, const cv::Mat& mask, cv::Mat* mask01, double clip = 0.0) {
  cv::Scalar mean, stddev;
  cv::meanStdDev(values, mean, stddev, mask);
  const double s = stddev[0] > 1e-9 ? stddev[0] : 1.0;
  cv::Mat out;
  values.convertTo(out, CV_32F, 1.0 / s, -mean[0] / s);
  if (clip > 0) {
    out = cv::min(out, clip);
    out = cv::max(out, -clip);
  }
  out.setTo(0.0f, mask == 0);
  mask.convertTo(*mask01, CV_32F);
  cv::threshold(*mask01, *mask01, 0.0, 1.0, cv::THRESH_BINARY);
  return out;
}

// Circular cross-correlation by DFT on a padded size large enough that the lags we read do not
// wrap: Correlate(I, T)(s) = sum_p T(p) I(p + s) for s in [0, out).
class Correlator {
 public:
  explicit Correlator(cv::Size image_size)
      : size_(cv::getOptimalDFTSize(image_size.width), cv::getOptimalDFTSize(image_size.height)) {}

  cv::Mat Spectrum(const cv::Mat& m) const {
    cv::Mat padded;
    cv::copyMakeBorder(m, padded, 0, size_.height - m.rows, 0, size_.width - m.cols,
                       cv::BORDER_CONSTANT, 0);
    cv::Mat spectrum;
    cv::dft(padded, spectrum, 0, m.rows);
    return spectrum;
  }

  cv::Mat Correlate(const cv::Mat& image_spectrum, const cv::Mat& template_spectrum,
                    cv::Size out) const {
    cv::Mat product, result;
    cv::mulSpectrums(image_spectrum, template_spectrum, product, 0, /*conjB=*/true);
    cv::idft(product, result, cv::DFT_REAL_OUTPUT | cv::DFT_SCALE, out.height);
    return result(cv::Rect(0, 0, out.width, out.height));
  }

 private:
  cv::Size size_;
};

// The peak of `surface` (CV_32F, (2r+1)^2, kInvalid where not evaluated) and the common checks.
// Fills ok/why/peak/distinctness; returns the integer peak location (surface coordinates).
cv::Point FindPeak(const cv::Mat& surface, RegistrationResult* result) {
  const cv::Mat valid = surface > kInvalid * 0.5f;
  double lo = 0, hi = 0;
  cv::Point lo_at, hi_at;
  if (cv::countNonZero(valid) == 0) {
    result->why = "no shift of the window has enough overlap";
    return {-1, -1};
  }
  cv::minMaxLoc(surface, &lo, &hi, &lo_at, &hi_at, valid);
  result->peak = hi;

  // Distinctness against the best other local maximum.
  cv::Mat dilated;
  cv::dilate(surface, dilated, cv::Mat::ones(3, 3, CV_8U), cv::Point(-1, -1), 1,
             cv::BORDER_CONSTANT, cv::Scalar(kInvalid));
  cv::Mat local_max = (surface >= dilated) & valid;
  cv::Rect around(hi_at.x - 1, hi_at.y - 1, 3, 3);
  around &= cv::Rect(0, 0, surface.cols, surface.rows);
  local_max(around).setTo(0);
  double second = lo;
  if (cv::countNonZero(local_max) > 0)
    cv::minMaxLoc(surface, nullptr, &second, nullptr, nullptr, local_max);
  result->distinctness = hi - second;

  const int r = surface.cols / 2;
  if (hi_at.x == 0 || hi_at.y == 0 || hi_at.x == surface.cols - 1 || hi_at.y == surface.rows - 1) {
    result->why = Format("peak on the search window's border at (%+.0f, %+.0f) cells", hi_at.x - r,
                         hi_at.y - r);
    result->on_border = true;
    return hi_at;
  }
  if (cv::countNonZero(valid(cv::Rect(hi_at.x - 1, hi_at.y - 1, 3, 3))) != 9) {
    result->why = "overlap too small around the peak for a sub-cell fit";
    return hi_at;
  }
  result->ok = true;
  return hi_at;
}

// Sub-cell offset of the maximum of a quadratic fitted (least squares) to the 3x3 neighbourhood
// of `at`; falls back to separate 1-D parabolas when the fit has no maximum within a cell.
cv::Point2d QuadraticPeak(const cv::Mat& s, cv::Point at) {
  double f[3][3];
  for (int j = -1; j <= 1; ++j)
    for (int i = -1; i <= 1; ++i) f[j + 1][i + 1] = s.at<float>(at.y + j, at.x + i);
  // f = a + b x + c y + d x^2 + e x y + g y^2 on {-1,0,1}^2: closed-form least squares.
  double sx = 0, sy = 0, sxy = 0, sxx = 0, syy = 0, sum = 0;
  for (int j = -1; j <= 1; ++j)
    for (int i = -1; i <= 1; ++i) {
      const double v = f[j + 1][i + 1];
      sum += v;
      sx += i * v;
      sy += j * v;
      sxy += i * j * v;
      sxx += i * i * v;
      syy += j * j * v;
    }
  const double b = sx / 6.0, c = sy / 6.0, e = sxy / 4.0;
  const double d = sxx / 2.0 - sum / 3.0, g = syy / 2.0 - sum / 3.0;
  const double det = 4.0 * d * g - e * e;
  if (d < 0 && det > 0) {
    const double x = (-2.0 * g * b + e * c) / det;
    const double y = (-2.0 * d * c + e * b) / det;
    if (std::abs(x) <= 1.0 && std::abs(y) <= 1.0) return {x, y};
  }
  auto parabola = [](double m, double z, double p) {
    const double den = m - 2.0 * z + p;
    return den < 0 ? std::clamp(0.5 * (m - p) / den, -0.5, 0.5) : 0.0;
  };
  return {parabola(f[1][0], f[1][1], f[1][2]), parabola(f[0][1], f[1][1], f[2][1])};
}

// The peak's shape: a quadratic fitted (least squares) to the valid cells of the 5x5 around
// `at`; sets the curvatures along its principal axes (positive = falls off) and the unit vector
// of the better-constrained one. A ridge (ripples, a long edge) has one weak axis: along it the
// position is ambiguous.
void SetPeakShape(const cv::Mat& s, cv::Point at, RegistrationResult* result) {
  // Least squares by the normal equations (6 unknowns, at most 25 points: well conditioned on
  // the integer grid).
  cv::Matx<double, 6, 6> ata = cv::Matx<double, 6, 6>::zeros();
  cv::Matx<double, 6, 1> atb = cv::Matx<double, 6, 1>::zeros();
  int points = 0;
  for (int j = -2; j <= 2; ++j) {
    for (int i = -2; i <= 2; ++i) {
      const int x = at.x + i, y = at.y + j;
      if (x < 0 || y < 0 || x >= s.cols || y >= s.rows) continue;
      const float v = s.at<float>(y, x);
      if (v <= kInvalid * 0.5f) continue;
      const double row[6] = {1.0,           double(i),     double(j),
                             double(i * i), double(i * j), double(j * j)};
      for (int p = 0; p < 6; ++p) {
        for (int q = 0; q < 6; ++q) ata(p, q) += row[p] * row[q];
        atb(p) += row[p] * v;
      }
      ++points;
    }
  }
  cv::Matx<double, 6, 1> c;
  if (points < 9 || !cv::solve(ata, atb, c, cv::DECOMP_CHOLESKY)) return;
  const double coef[6] = {c(0), c(1), c(2), c(3), c(4), c(5)};
  // Hessian of the fit: [[2 c3, c4], [c4, 2 c5]]; its eigenvalues are <= 0 at a maximum.
  const double hxx = 2 * coef[3], hxy = coef[4], hyy = 2 * coef[5];
  const double mean = 0.5 * (hxx + hyy),
               diff = std::sqrt(0.25 * (hxx - hyy) * (hxx - hyy) + hxy * hxy);
  const double strong = -(mean - diff), weak = -(mean + diff);  // Largest and smallest fall-off.
  result->strong_curvature = strong;
  result->weak_curvature = weak;
  // Eigenvector of the most negative eigenvalue (mean - diff).
  double ux = hxy, uy = (mean - diff) - hxx;
  if (std::abs(ux) + std::abs(uy) < 1e-12) ux = hxx <= hyy ? 1.0 : 0.0, uy = 1.0 - ux;
  const double n = std::hypot(ux, uy);
  result->strong_axis_x = ux / n;
  result->strong_axis_y = uy / n;
}

// Sub-cell offset of a Gaussian-shaped peak: a parabola through the logarithms of the three values
// along each axis (exact for a sampled Gaussian); falls back to the quadratic fit when a value is
// not positive.
cv::Point2d GaussianPeak(const cv::Mat& s, cv::Point at) {
  const float z = s.at<float>(at.y, at.x);
  const float l = s.at<float>(at.y, at.x - 1), r = s.at<float>(at.y, at.x + 1);
  const float u = s.at<float>(at.y - 1, at.x), d = s.at<float>(at.y + 1, at.x);
  if (std::min({z, l, r, u, d}) <= 0.0f) return QuadraticPeak(s, at);
  auto log_parabola = [](double m, double c, double p) {
    m = std::log(m), c = std::log(c), p = std::log(p);
    const double den = m - 2.0 * c + p;
    return den < 0 ? std::clamp(0.5 * (m - p) / den, -0.5, 0.5) : 0.0;
  };
  return {log_parabola(l, z, r), log_parabola(u, z, d)};
}

// Weights exp(-2 pi^2 sigma^2 |f|^2) over a DFT of `size` (f in cycles per cell, wrapped), so the
// inverse transform of a pure phase ramp is a Gaussian of `sigma_cells` centred on the shift.
cv::Mat GaussianSpectralWeight(cv::Size size, double sigma_cells) {
  auto axis = [&](int n) {
    cv::Mat w(n, 1, CV_32F);
    for (int k = 0; k < n; ++k) {
      const double f = (k <= n / 2 ? k : k - n) / static_cast<double>(n);
      w.at<float>(k) = static_cast<float>(
          std::exp(-2.0 * std::numbers::pi * std::numbers::pi * sigma_cells * sigma_cells * f * f));
    }
    return w;
  };
  const cv::Mat wy = axis(size.height), wx = axis(size.width);
  return wy * wx.t();
}

// The frame's box to use: the data bounding box, or the options' patch around the mask centroid.
cv::Rect FrameBox(const cv::Mat& frame_mask, int patch_cells) {
  if (patch_cells <= 0) return cv::boundingRect(frame_mask);
  // The centroid from every 4th cell of every 4th row: within a cell or two of the exact one, at
  // a sixteenth of the cost on a whole projected frame.
  constexpr int kStep = 4;
  double sx = 0, sy = 0, n = 0;
  for (int y = kStep / 2; y < frame_mask.rows; y += kStep) {
    const uint8_t* row = frame_mask.ptr<uint8_t>(y);
    for (int x = kStep / 2; x < frame_mask.cols; x += kStep) {
      if (row[x]) sx += x, sy += y, ++n;
    }
  }
  if (n == 0) {
    const cv::Rect bbox = cv::boundingRect(frame_mask);  // Small or thin: look at every cell.
    if (bbox.empty()) return bbox;
    const cv::Moments m = cv::moments(frame_mask, /*binaryImage=*/true);
    sx = m.m10, sy = m.m01, n = m.m00;
  }
  const int cx = static_cast<int>(std::lround(sx / n));
  const int cy = static_cast<int>(std::lround(sy / n));
  cv::Rect patch(cx - patch_cells / 2, cy - patch_cells / 2, patch_cells, patch_cells);
  return patch & cv::Rect(0, 0, frame_mask.cols, frame_mask.rows);
}

// The texture of the mosaic over the overlap at the peak: the std of the mosaic band-passed
// (smoothed by texture_sigma_cells, minus its local mean over highpass_sigma_cells), so that
// neither speckle nor slow gain changes count as features.
void SetTexture(const cv::Mat& mosaic_values, const cv::Mat& mosaic_alpha, const cv::Mat& fmask,
                cv::Rect fbox, cv::Point mosaic_at, const RegistrationOptions& options,
                RegistrationResult* result) {
  const cv::Rect mbox(mosaic_at.x, mosaic_at.y, fbox.width, fbox.height);
  cv::Mat both = (mosaic_alpha(mbox) != 0) & (fmask(fbox) != 0);
  if (options.texture_sigma_cells <= 0 || options.highpass_sigma_cells <= 0) {
    result->texture = TextureOf(mosaic_values(mbox), both);
    return;
  }
  const cv::Mat band = BandPassed(mosaic_values(mbox), mosaic_alpha(mbox),
                                  options.highpass_sigma_cells, options.texture_sigma_cells);
  cv::Scalar mean, stddev;
  if (cv::countNonZero(both) == 0) {
    result->texture = 0;
    return;
  }
  cv::meanStdDev(band, mean, stddev, both);
  result->texture = stddev[0];
}

void SetReliable(double min_peak, double min_distinctness, double min_texture,
                 RegistrationResult* result) {
  if (!result->ok) return;
  if (result->texture < min_texture) {
    result->why = Format("featureless: texture %.2f below %.2f", result->texture, min_texture);
  } else if (result->peak < min_peak) {
    result->why = Format("weak peak %.3f below %.3f", result->peak, min_peak);
  } else if (result->distinctness < min_distinctness) {
    result->why = Format("ambiguous peak: distinctness %.3f below %.3f", result->distinctness,
                         min_distinctness);
  } else {
    result->reliable = true;
  }
}

}  // namespace

namespace {

// Box-averages `values` by `d` (its size a multiple of d); the mask keeps only coarse cells whose
// d x d fine cells all hold data, so no coarse value mixes data and emptiness.
void Decimate(const cv::Mat& values, const cv::Mat& mask, int d, cv::Mat* coarse_values,
              cv::Mat* coarse_mask) {
  const cv::Size size(values.cols / d, values.rows / d);
  cv::resize(values, *coarse_values, size, 0, 0, cv::INTER_AREA);
  cv::Mat full;
  cv::threshold(mask, full, 0, 255, cv::THRESH_BINARY);
  cv::Mat coverage;
  cv::resize(full, coverage, size, 0, 0, cv::INTER_AREA);
  *coarse_mask = coverage >= 255;
}

}  // namespace

RegistrationResult RegisterOnMosaic(const TileMosaic& mosaic, const GridRaster& raster,
                                    Matcher matcher, const RegistrationOptions& options) {
  const int d = std::max(1, options.decimation);
  // The radius in whole coarse cells, so the frame sits on the coarse grid inside the mosaic.
  const int r_coarse = (options.search_radius_cells + d - 1) / d;
  const int r = r_coarse * d;
  if (raster.values.empty() || options.search_radius_cells < 1) {
    RegistrationResult result;
    result.why = raster.values.empty() ? "nothing projected" : "search_radius_cells must be >= 1";
    return result;
  }
  // The patch with a margin for the band-pass filter; the matcher finds the same patch in it
  // (the centroid of the cropped mask stays within a cell or two of the full mask's).
  const int margin = options.patch_cells > 0 && options.highpass_sigma_cells > 0
                         ? static_cast<int>(std::ceil(3.0 * options.highpass_sigma_cells)) + d
                         : 0;
  const cv::Rect patch = FrameBox(raster.mask, options.patch_cells);
  cv::Rect crop = cv::Rect(patch.x - margin, patch.y - margin, patch.width + 2 * margin,
                           patch.height + 2 * margin) &
                  cv::Rect(0, 0, raster.values.cols, raster.values.rows);
  crop.width -= crop.width % d;  // Whole coarse cells.
  crop.height -= crop.height % d;
  if (crop.width < d || crop.height < d) {
    RegistrationResult result;
    result.why = "frame has fewer valid cells than min_overlap_cells";
    return result;
  }
  const CellBox box{raster.col0 + crop.x - r, raster.row0 + crop.y - r,
                    raster.col0 + crop.x + crop.width + r, raster.row0 + crop.y + crop.height + r};
  cv::Mat values, alpha;
  mosaic.Render(box, &values, &alpha);
  RegistrationOptions cropped = options;
  if (margin == 0) cropped.patch_cells = 0;  // The crop is the patch.
  cv::Mat fv = raster.values(crop), fm = raster.mask(crop);
  if (d > 1) {
    // Everything in coarse cells; the shift comes back in fine ones.
    Decimate(cv::Mat(values), cv::Mat(alpha), d, &values, &alpha);
    Decimate(fv, fm, d, &fv, &fm);
    cropped.search_radius_cells = r_coarse;
    cropped.patch_cells = (cropped.patch_cells + d - 1) / d;
    cropped.min_overlap_cells = std::max(1, options.min_overlap_cells / (d * d));
    cropped.highpass_sigma_cells /= d;
    cropped.smooth_sigma_cells /= d;
    cropped.texture_sigma_cells /= d;
  }
  RegistrationResult result = matcher == Matcher::kPhase
                                  ? RegisterPhase(values, alpha, fv, fm, cropped)
                                  : RegisterNcc(values, alpha, fv, fm, cropped);
  result.dx_cells *= d;
  result.dy_cells *= d;
  return result;
}

std::optional<CellBox> RegistrationClip(const FanProjector::Footprint& footprint,
                                        const RegistrationOptions& options) {
  if (options.patch_cells <= 0) return std::nullopt;
  // As FrameBox: the patch's top-left at the centroid cell minus half the side; then the margin
  // RegisterOnMosaic crops with, and one cell more so a centroid recomputed on the clipped mask
  // rounding the other way still finds its margin.
  const int d = std::max(1, options.decimation);
  const int64_t margin =
      (options.highpass_sigma_cells > 0
           ? static_cast<int64_t>(std::ceil(3.0 * options.highpass_sigma_cells)) + d
           : 0) +
      1;
  const int64_t cx = static_cast<int64_t>(std::floor(footprint.centroid_col));
  const int64_t cy = static_cast<int64_t>(std::floor(footprint.centroid_row));
  const int64_t half = options.patch_cells / 2;
  const CellBox patch{cx - half - margin, cy - half - margin,
                      cx - half + options.patch_cells + margin,
                      cy - half + options.patch_cells + margin};
  return patch.Intersect(footprint.box);
}

bool ShiftRasterByWholeCells(double dx_cells, double dy_cells, double max_residual_cells,
                             GridRaster* raster) {
  const double rx = std::round(dx_cells), ry = std::round(dy_cells);
  if (std::abs(dx_cells - rx) > max_residual_cells || std::abs(dy_cells - ry) > max_residual_cells)
    return false;
  raster->col0 += static_cast<int64_t>(rx);
  raster->row0 += static_cast<int64_t>(ry);
  return true;
}

double TextureOf(const cv::Mat& values, const cv::Mat& mask) {
  if (values.empty()) return 0.0;
  if (!mask.empty() && cv::countNonZero(mask) == 0) return 0.0;
  cv::Scalar mean, stddev;
  cv::meanStdDev(values, mean, stddev, mask);
  return stddev[0];
}

RegistrationResult RegisterNcc(const cv::Mat& mosaic_values, const cv::Mat& mosaic_alpha,
                               const cv::Mat& frame_values, const cv::Mat& frame_mask,
                               const RegistrationOptions& options) {
  RegistrationResult result;
  const int r = options.search_radius_cells;
  result.why = CheckInputs(mosaic_values, mosaic_alpha, frame_values, frame_mask, r);
  if (!result.why.empty()) return result;
  const cv::Rect fbox = FrameBox(frame_mask, options.patch_cells);
  if (fbox.area() < options.min_overlap_cells ||
      cv::countNonZero(frame_mask(fbox)) < options.min_overlap_cells) {
    result.why = "frame has fewer valid cells than min_overlap_cells";
    return result;
  }
  // The mosaic cells any shift of the frame's box can reach.
  const cv::Rect mbox(fbox.x, fbox.y, fbox.width + 2 * r, fbox.height + 2 * r);

  cv::Mat fm, mm, f, m;
  if (options.highpass_sigma_cells > 0) {
    // Filtered with a margin around each box, so that cutting the patch out of the frame does
    // not make a border the mosaic (whose box is wider) does not have.
    const int margin = static_cast<int>(std::ceil(3.0 * options.highpass_sigma_cells));
    auto band = [&](const cv::Mat& values, const cv::Mat& mask, cv::Rect box) {
      const cv::Rect grown = cv::Rect(box.x - margin, box.y - margin, box.width + 2 * margin,
                                      box.height + 2 * margin) &
                             cv::Rect(0, 0, values.cols, values.rows);
      const cv::Mat b = BandPassed(values(grown), mask(grown), options.highpass_sigma_cells,
                                   options.smooth_sigma_cells);
      return b(cv::Rect(box.x - grown.x, box.y - grown.y, box.width, box.height));
    };
    f = Normalised(band(frame_values, frame_mask, fbox), frame_mask(fbox), &fm,
                   options.clip_sigmas);
    m = Normalised(band(mosaic_values, mosaic_alpha, mbox), mosaic_alpha(mbox), &mm,
                   options.clip_sigmas);
  } else {
    f = Normalised(frame_values(fbox), frame_mask(fbox), &fm);
    m = Normalised(mosaic_values(mbox), mosaic_alpha(mbox), &mm);
  }
  // The six sums of the masked NCC at every shift s: n = sum fm mm, sf = sum f mm, sf2 = sum f^2
  // mm, sm = sum fm m, sm2 = sum fm m^2 (each at p + s on the mosaic side) and sfm = sum f m. A
  // side whose mask is full (the usual case: a patch inside the fan, on mosaic already covered)
  // makes some of them box sums (integral images) or constants; the rest are DFT correlations.
  const cv::Size out(2 * r + 1, 2 * r + 1);
  const bool frame_full = cv::countNonZero(fm) == static_cast<int>(fm.total());
  const bool mosaic_full = cv::countNonZero(mm) == static_cast<int>(mm.total());
  const Correlator corr(mbox.size());
  const cv::Mat spec_m = corr.Spectrum(m), spec_f = corr.Spectrum(f);
  const cv::Mat sfm = corr.Correlate(spec_m, spec_f, out);
  cv::Mat n, sf, sf2, sm, sm2;
  if (mosaic_full) {
    n = cv::Mat(out, CV_32F, cv::Scalar(cv::sum(fm)[0]));
    sf = cv::Mat(out, CV_32F, cv::Scalar(cv::sum(f)[0]));
    sf2 = cv::Mat(out, CV_32F, cv::Scalar(f.dot(f)));
  } else {
    const cv::Mat spec_mm = corr.Spectrum(mm);
    sf = corr.Correlate(spec_mm, spec_f, out);
    sf2 = corr.Correlate(spec_mm, corr.Spectrum(f.mul(f)), out);
    if (!frame_full) n = corr.Correlate(spec_mm, corr.Spectrum(fm), out);
  }
  if (frame_full) {
    // Sums of the mosaic over the frame's box at each shift.
    cv::Mat sum_m, sum_m2, sum_mm;
    cv::integral(m, sum_m, sum_m2, CV_64F, CV_64F);
    if (!mosaic_full) cv::integral(mm, sum_mm, CV_64F);
    auto box = [&](const cv::Mat& integral, int x, int y) {
      return static_cast<float>(integral.at<double>(y + fbox.height, x + fbox.width) -
                                integral.at<double>(y, x + fbox.width) -
                                integral.at<double>(y + fbox.height, x) +
                                integral.at<double>(y, x));
    };
    sm.create(out, CV_32F);
    sm2.create(out, CV_32F);
    if (!mosaic_full) n.create(out, CV_32F);
    for (int y = 0; y < out.height; ++y) {
      for (int x = 0; x < out.width; ++x) {
        sm.at<float>(y, x) = box(sum_m, x, y);
        sm2.at<float>(y, x) = box(sum_m2, x, y);
        if (!mosaic_full) n.at<float>(y, x) = box(sum_mm, x, y);
      }
    }
  } else {
    const cv::Mat spec_fm = corr.Spectrum(fm);
    sm = corr.Correlate(spec_m, spec_fm, out);
    sm2 = corr.Correlate(corr.Spectrum(m.mul(m)), spec_fm, out);
  }

  cv::Mat surface(out, CV_32F);
  for (int y = 0; y < out.height; ++y) {
    for (int x = 0; x < out.width; ++x) {
      const double cnt = std::round(n.at<float>(y, x));
      float& s = surface.at<float>(y, x);
      s = kInvalid;
      if (cnt < options.min_overlap_cells) continue;
      const double a = sf.at<float>(y, x), b = sm.at<float>(y, x);
      const double var_f = cnt * sf2.at<float>(y, x) - a * a;
      const double var_m = cnt * sm2.at<float>(y, x) - b * b;
      if (var_f <= kMinVariancePerCell * cnt * cnt || var_m <= kMinVariancePerCell * cnt * cnt)
        continue;
      s = static_cast<float>((cnt * sfm.at<float>(y, x) - a * b) / std::sqrt(var_f * var_m));
    }
  }
  const cv::Point at = FindPeak(surface, &result);
  if (at.x < 0) return result;
  SetTexture(mosaic_values(mbox), mosaic_alpha(mbox), frame_mask, fbox, at, options, &result);
  if (!result.ok) return result;
  // The log-parabola fit: the least-squares quadratic on the 3x3 pulls a sharp peak towards the
  // integer cell, a bias a frame-to-mosaic chain adds up ping after ping (docs/mosaicing.md).
  const cv::Point2d sub = GaussianPeak(surface, at);
  SetPeakShape(surface, at, &result);
  result.dx_cells = at.x - r + sub.x;
  result.dy_cells = at.y - r + sub.y;
  SetReliable(options.min_ncc_peak, options.min_ncc_distinctness, options.min_texture, &result);
  return result;
}

RegistrationResult RegisterPhase(const cv::Mat& mosaic_values, const cv::Mat& mosaic_alpha,
                                 const cv::Mat& frame_values, const cv::Mat& frame_mask,
                                 const RegistrationOptions& options) {
  RegistrationResult result;
  const int r = options.search_radius_cells;
  result.why = CheckInputs(mosaic_values, mosaic_alpha, frame_values, frame_mask, r);
  if (!result.why.empty()) return result;
  const cv::Rect fbox = FrameBox(frame_mask, options.patch_cells);
  const cv::Rect cbox(fbox.x + r, fbox.y + r, fbox.width, fbox.height);  // Same box, mosaic.
  if (fbox.width < 2 || fbox.height < 2) {
    result.why = "frame has fewer valid cells than min_overlap_cells";
    return result;
  }
  const cv::Mat common = (frame_mask(fbox) != 0) & (mosaic_alpha(cbox) != 0);
  if (cv::countNonZero(common) < options.min_overlap_cells) {
    result.why = "overlap of frame and mosaic smaller than min_overlap_cells";
    return result;
  }
  // Mean-filled (so zero after normalising) outside each side's data, then windowed.
  cv::Mat fm, mm;
  cv::Mat f = Normalised(frame_values(fbox), frame_mask(fbox), &fm);
  cv::Mat m = Normalised(mosaic_values(cbox), mosaic_alpha(cbox), &mm);
  cv::Mat window;
  cv::createHanningWindow(window, fbox.size(), CV_32F);
  f = f.mul(window);
  m = m.mul(window);

  const cv::Size dft_size(cv::getOptimalDFTSize(fbox.width + r),
                          cv::getOptimalDFTSize(fbox.height + r));
  auto spectrum = [&](const cv::Mat& a) {
    cv::Mat padded, s;
    cv::copyMakeBorder(a, padded, 0, dft_size.height - a.rows, 0, dft_size.width - a.cols,
                       cv::BORDER_CONSTANT, 0);
    cv::dft(padded, s, cv::DFT_COMPLEX_OUTPUT, a.rows);
    return s;
  };
  const cv::Mat sm = spectrum(m), sf = spectrum(f);
  cv::Mat cross;
  cv::mulSpectrums(sm, sf, cross, 0, /*conjB=*/true);  // Lag s: sum_p f(p) m(p + s).
  cv::Mat planes[2];
  cv::split(cross, planes);
  cv::Mat mag;
  cv::magnitude(planes[0], planes[1], mag);
  mag += 1e-12f * static_cast<float>(cv::norm(mag, cv::NORM_INF)) + 1e-30f;
  // Whitened, then low-passed by a Gaussian so the peak is a smooth Gaussian whose sub-cell centre
  // a log-parabola finds without the bias of a centroid on a sinc; scaled so that a perfect match
  // peaks at 1.
  const cv::Mat weight = GaussianSpectralWeight(dft_size, kPhaseSigmaCells);
  const double peak_scale = cv::mean(weight)[0];
  cv::divide(planes[0], mag, planes[0], 1.0 / peak_scale);
  cv::divide(planes[1], mag, planes[1], 1.0 / peak_scale);
  planes[0] = planes[0].mul(weight);
  planes[1] = planes[1].mul(weight);
  cv::merge(planes, 2, cross);
  cv::Mat corr;
  cv::idft(cross, corr, cv::DFT_REAL_OUTPUT | cv::DFT_SCALE);

  // Lags [-r, r] from the circular surface.
  const cv::Size out(2 * r + 1, 2 * r + 1);
  cv::Mat surface(out, CV_32F);
  for (int y = 0; y < out.height; ++y) {
    const int cy = (y - r + dft_size.height) % dft_size.height;
    for (int x = 0; x < out.width; ++x) {
      const int cx = (x - r + dft_size.width) % dft_size.width;
      surface.at<float>(y, x) = corr.at<float>(cy, cx);
    }
  }
  const cv::Point at = FindPeak(surface, &result);
  if (at.x < 0) return result;
  // Texture over the mosaic at the peak (the grown mosaic box, where the peak is in reach).
  const cv::Rect mbox(fbox.x, fbox.y, fbox.width + 2 * r, fbox.height + 2 * r);
  SetTexture(mosaic_values(mbox), mosaic_alpha(mbox), frame_mask, fbox, at, options, &result);
  if (!result.ok) return result;
  const cv::Point2d sub = GaussianPeak(surface, at);
  result.dx_cells = at.x - r + sub.x;
  result.dy_cells = at.y - r + sub.y;
  SetReliable(options.min_phase_peak, options.min_phase_distinctness, options.min_texture, &result);
  return result;
}

}  // namespace fls::subsea
