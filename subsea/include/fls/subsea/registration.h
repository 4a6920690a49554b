// Registration of a projected frame against the mosaic (the paper's section 3): a translation
// search in a neighbourhood of the navigation guess, by masked normalised cross-correlation
// (the paper's "normalised correlation coefficient") or by phase correlation (its future work,
// after Hurtos et al.), plus the measures a caller needs to tell a featureless seabed, where it
// should keep the navigation pose, from one where the correlation can be trusted.
//
// Conventions shared by both methods:
//  - `frame_values`/`frame_mask` (CV_8UC1, h x w) is the frame projected at its navigation
//    position (a GridRaster); `mosaic_values`/`mosaic_alpha` (CV_8UC1) is the mosaic rendered over
//    the frame's box grown by r = `search_radius_cells` on every side, so it is (h + 2r) x (w + 2r)
//    and the frame's top-left cell sits at (r, r) in it. Masks: non-zero = data.
//  - The result (dx, dy) is in cells, east = +x (cols), south = +y (rows), and is the shift to ADD
//    to the frame's position: frame(x, y) ~ mosaic(x + r + dx, y + r + dy). So the corrected
//    raster goes at col0 + dx, row0 + dy, i.e. easting += dx * cell_m, northing -= dy * cell_m.
//  - Only cells where both sides hold data count.
//
// Pure functions of their inputs; thread-safe.
#pragma once

#include <opencv2/core.hpp>
#include <optional>
#include <string>

#include "fls/common/tile_mosaic.h"
#include "fls/subsea/projector.h"

namespace fls::subsea {

// The translation that best aligns a projected frame with the mosaic, and how trustworthy it is.
struct RegistrationResult {
  bool ok = false;                    // A peak was found strictly inside the search window.
  bool on_border = false;             // The best shift lay on the window's border (!ok): the
                                      // true one may be further; a wider search may find it.
  bool reliable = false;              // ok, and peak, distinctness and texture pass the options'
                                      // thresholds; when false a caller should keep navigation.
  double dx_cells = 0, dy_cells = 0;  // Shift to ADD to the frame's position (sub-cell).
  double peak = 0;          // NCC in [-1, 1], or the phase-correlation response (normalised
                            // cross-power surface value at the peak, <= 1).
  double distinctness = 0;  // peak - second, where second is the highest other local maximum of
                            // the surface (3x3), or its lowest value when there is none; same
                            // units as `peak`.
  double texture = 0;       // Std of the mosaic over the overlap at the peak (0..255 scale).
  // RegisterNcc: the peak's fall-off (surface units per cell^2, from a quadratic on its 5x5)
  // along its best- and worst-constrained axes, and the unit vector (x east, y south) of the
  // best. weak << strong: a ridge (ripples, a long edge) along which the shift is ambiguous.
  double strong_curvature = 0, weak_curvature = 0;
  double strong_axis_x = 1, strong_axis_y = 0;
  std::string why;  // Set when !ok or !reliable: a short reason for logs.
};

struct RegistrationOptions {
  int search_radius_cells = 10;  // r: shifts in [-r, r] in x and y are searched.
  int patch_cells = 0;           // 0: the whole overlap; else a square patch of this side around
                                 // the centroid of the frame's mask (the paper uses 20).
  int min_overlap_cells = 400;   // Fewer common cells at a shift: that shift is not considered.
  // RegisterNcc: both sides minus their local mean (a masked Gaussian of this sigma) before
  // correlating, so slow intensity changes (the beam's range profile, gain) do not pull the peak;
  // 0: raw values, as the paper.
  double highpass_sigma_cells = 4.0;
  // RegisterNcc, with the high-pass: both sides smoothed first by a masked Gaussian of this sigma,
  // which damps single-ping speckle (a ping against an averaged mosaic); 0: no smoothing.
  double smooth_sigma_cells = 1.5;
  // RegisterNcc, with the high-pass: band-passed values beyond this many standard deviations are
  // clipped, so that a few strong features (highlights, and shadows that shorten as the vehicle
  // nears) weigh no more than the texture; 0: no clipping.
  double clip_sigmas = 0.0;
  // RegisterOnMosaic: correlate on cells this many times coarser (box-averaged; the radius,
  // patch and filter widths above stay in fine cells), for speed; the shift comes back in fine
  // cells. 1: full resolution.
  int decimation = 1;
  // Thresholds for `reliable`.
  double min_texture = 2.0;  // Std of the band-passed mosaic, 0..255 scale.
  // `texture` is the std of the mosaic smoothed by this sigma and high-passed as above (0, or no
  // high-pass: the raw std), so speckle and slow gain changes are not taken for features.
  double texture_sigma_cells = 2.0;
  double min_ncc_peak = 0.3;             // RegisterNcc.
  double min_ncc_distinctness = 0.03;    // RegisterNcc, NCC units.
  double min_phase_peak = 0.1;           // RegisterPhase.
  double min_phase_distinctness = 0.03;  // RegisterPhase.
};

// Masked normalised cross-correlation evaluated at every integer shift of the window (six
// FFT-based correlations, so the cost hardly depends on r), then a sub-cell peak by a quadratic
// fit on its 3x3 neighbourhood. ok = false (with `why`) on inconsistent sizes, too small an
// overlap, a flat surface, or a peak on the window's border.
RegistrationResult RegisterNcc(const cv::Mat& mosaic_values, const cv::Mat& mosaic_alpha,
                               const cv::Mat& frame_values, const cv::Mat& frame_mask,
                               const RegistrationOptions& options);

// Phase correlation between the frame's data box and the same box of the mosaic at the navigation
// position: masked-out cells set to the mean of the valid ones, a Hanning window (as
// cv::phaseCorrelate), the whitened cross-power spectrum low-passed by a Gaussian (sigma 1 cell)
// so the peak is a smooth Gaussian, the peak searched only within [-r, r] and located to sub-cell
// by log-parabolas. Hand-rolled rather than cv::phaseCorrelate, which searches the whole plane
// and gives no secondary peak. A perfect match peaks at 1. Same failure cases as RegisterNcc,
// except that a true shift beyond the window usually shows as a weak noise peak (!reliable)
// rather than a border peak, the phase surface being spiky.
RegistrationResult RegisterPhase(const cv::Mat& mosaic_values, const cv::Mat& mosaic_alpha,
                                 const cv::Mat& frame_values, const cv::Mat& frame_mask,
                                 const RegistrationOptions& options);

enum class Matcher { kNcc, kPhase };

// Registers a projected frame against a tile mosaic: crops the frame to the options' patch (its
// whole box when patch_cells is 0), renders only the mosaic cells a shift within the search
// radius can reach, and runs the matcher. Same result conventions as RegisterNcc/RegisterPhase,
// with the shift relative to the raster's own position. The per-frame cost depends on the patch
// and the radius, not on the mosaic's size.
RegistrationResult RegisterOnMosaic(const TileMosaic& mosaic, const GridRaster& raster,
                                    Matcher matcher, const RegistrationOptions& options);

// The frame cells RegisterOnMosaic reads with `options` from a frame landing on `footprint`: the
// patch around the fan's centroid, grown by the band-pass filter's margin. A raster projected only
// over this box (FanProjector::Project with it as the clip) registers as the whole frame would,
// so a caller can register first and project the whole frame once, where registration puts it.
// nullopt when options.patch_cells is 0: the whole frame is read.
std::optional<CellBox> RegistrationClip(const FanProjector::Footprint& footprint,
                                        const RegistrationOptions& options);

// Moves `raster` by the shift rounded to whole cells when what rounding leaves is at most
// `max_residual_cells` on each axis (a placement error of that much, instead of re-projecting the
// frame); true if it did. Else leaves it and returns false: re-project at the corrected pose.
bool ShiftRasterByWholeCells(double dx_cells, double dy_cells, double max_residual_cells,
                             GridRaster* raster);

// Standard deviation of `values` (CV_8UC1) over the non-zero cells of `mask` (CV_8UC1, same size;
// empty for all cells); 0 when no cell counts. Low on a featureless seabed.
double TextureOf(const cv::Mat& values, const cv::Mat& mask);

}  // namespace fls::subsea
