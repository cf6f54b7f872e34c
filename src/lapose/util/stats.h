// Order statistics shared by eval, the tracker's summary, the demo and the
// metrics: the nearest-rank quantile, index floor(q·(n−1) + 0.5) of the sorted
// values (the median of an even count is the upper middle value).
#pragma once

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <vector>

namespace lapose {

inline double Quantile(std::vector<double> v, double q, double if_empty = std::numeric_limits<double>::quiet_NaN()) {
  if (v.empty()) return if_empty;
  const size_t k = std::min(v.size() - 1, static_cast<size_t>(std::floor(q * (v.size() - 1) + 0.5)));
  std::nth_element(v.begin(), v.begin() + k, v.end());
  return v[k];
}

inline double Median(std::vector<double> v, double if_empty = std::numeric_limits<double>::quiet_NaN()) {
  return Quantile(std::move(v), 0.5, if_empty);
}

inline double Mean(const std::vector<double>& v) {
  return v.empty() ? std::numeric_limits<double>::quiet_NaN() : std::accumulate(v.begin(), v.end(), 0.0) / v.size();
}

}  // namespace lapose
