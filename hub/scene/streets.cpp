#include "hub/scene/streets.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <set>

#include <fmt/format.h>
#include <opencv2/imgproc.hpp>
#include <opencv2/ximgproc.hpp>

namespace livemap::hub {

namespace {

constexpr int kDx[8] = {1, 1, 0, -1, -1, -1, 0, 1};
constexpr int kDy[8] = {0, 1, 1, 1, 0, -1, -1, -1};

struct Edge {
  std::vector<cv::Point> px;  // pixel path, node pixel to node pixel
  int a = -1, b = -1;
  bool alive = true;
};

double path_length(const std::vector<cv::Point>& p) {
  double l = 0;
  for (std::size_t k = 1; k < p.size(); ++k) l += std::hypot(p[k].x - p[k - 1].x, p[k].y - p[k - 1].y);
  return l;
}

}  // namespace

Result<StreetGraph> streets_from_surface(const geo::Dsm& dsm, const geo::Dsm& dem, const StreetOptions& o) {
  if (dsm.width() != dem.width() || dsm.height() != dem.height() || std::fabs(dsm.x0() - dem.x0()) > 1e-6 ||
      std::fabs(dsm.y0() - dem.y0()) > 1e-6 || std::fabs(dsm.sx() - dem.sx()) > 1e-9 || std::fabs(dsm.sy() - dem.sy()) > 1e-9) {
    return make_error(ErrorCode::kInvalidArgument, "the DSM and the DEM are not on the same grid");
  }
  const int w = dsm.width(), h = dsm.height();
  const double s = dsm.spacing();
  // Open ground: the surface within max_height of the bare ground.
  cv::Mat open(h, w, CV_8U, cv::Scalar(0));
  for (int j = 0; j < h; ++j) {
    for (int i = 0; i < w; ++i) {
      const float a = dsm.node(i, j), b = dem.node(i, j);
      if (!std::isnan(a) && !std::isnan(b) && a - b <= o.max_height_m) open.at<uint8_t>(j, i) = 255;
    }
  }
  StreetGraph out;
  out.open_share = cv::countNonZero(open) / static_cast<double>(w * h);
  // Gaps narrower than a street go (an opening by a disc of that width); so do open areas
  // that do not reach the raster's edge (courtyards, light wells) and small pieces.
  const int k = std::max(3, static_cast<int>(std::lround(o.min_width_m / s)) | 1);
  cv::morphologyEx(open, open, cv::MORPH_OPEN, cv::getStructuringElement(cv::MORPH_ELLIPSE, {k, k}));
  cv::Mat labels, stats, centroids;
  const int n_comp = cv::connectedComponentsWithStats(open, labels, stats, centroids, 8, CV_32S);
  std::vector<bool> keep(static_cast<std::size_t>(n_comp), false);
  for (int c = 1; c < n_comp; ++c) {
    const int x = stats.at<int>(c, cv::CC_STAT_LEFT), y = stats.at<int>(c, cv::CC_STAT_TOP);
    const int cw = stats.at<int>(c, cv::CC_STAT_WIDTH), ch = stats.at<int>(c, cv::CC_STAT_HEIGHT);
    const bool border = x == 0 || y == 0 || x + cw == w || y + ch == h;
    keep[static_cast<std::size_t>(c)] = border && stats.at<int>(c, cv::CC_STAT_AREA) * s * s >= o.min_area_m2;
  }
  for (int j = 0; j < h; ++j) {
    for (int i = 0; i < w; ++i) {
      if (!keep[static_cast<std::size_t>(labels.at<int>(j, i))]) open.at<uint8_t>(j, i) = 0;
    }
  }
  // Streets run on past the raster's edge: the mask is extended outwards (its edge rows and
  // columns repeated) before its centre lines are taken, so a street crossing the edge ends
  // there, rather than the skeleton bending along the edge; then cut back.
  const int margin_px = std::max(8, 2 * k);
  cv::Mat padded, dist_padded, skel_padded;
  cv::copyMakeBorder(open, padded, margin_px, margin_px, margin_px, margin_px, cv::BORDER_REPLICATE);
  cv::distanceTransform(padded, dist_padded, cv::DIST_L2, 5);
  cv::ximgproc::thinning(padded, skel_padded, cv::ximgproc::THINNING_ZHANGSUEN);
  const cv::Rect inner(margin_px, margin_px, w, h);
  cv::Mat dist = dist_padded(inner).clone(), skel = skel_padded(inner).clone();

  auto on = [&](int x, int y) { return x >= 0 && y >= 0 && x < w && y < h && skel.at<uint8_t>(y, x) != 0; };
  cv::Mat degree(h, w, CV_8U, cv::Scalar(0));
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      if (!on(x, y)) continue;
      int d = 0;
      for (int q = 0; q < 8; ++q) d += on(x + kDx[q], y + kDy[q]) ? 1 : 0;
      degree.at<uint8_t>(y, x) = static_cast<uint8_t>(d);
    }
  }
  // Nodes: clusters of junction pixels (degree ≥ 3, 8-connected) and line ends (degree 1).
  cv::Mat junction = (degree >= 3) & (skel != 0);
  cv::Mat node_label;
  const int n_junction = cv::connectedComponents(junction, node_label, 8, CV_32S) - 1;
  std::vector<cv::Point2d> node_sum(static_cast<std::size_t>(n_junction));
  std::vector<int> node_count(static_cast<std::size_t>(n_junction), 0);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      int& l = node_label.at<int>(y, x);
      --l;  // -1: not a junction
      if (l >= 0) {
        node_sum[static_cast<std::size_t>(l)] += cv::Point2d(x, y);
        ++node_count[static_cast<std::size_t>(l)];
      } else if (on(x, y) && degree.at<uint8_t>(y, x) <= 1) {
        l = static_cast<int>(node_sum.size());
        node_sum.emplace_back(x, y);
        node_count.push_back(1);
      }
    }
  }
  const std::size_t n_nodes = node_sum.size();
  std::vector<cv::Point2d> node_px(n_nodes);
  for (std::size_t n = 0; n < n_nodes; ++n) node_px[n] = node_sum[n] / node_count[n];

  // Edges: from each node pixel along degree-2 pixels to the next node pixel.
  std::vector<Edge> edges;
  std::set<std::pair<int, int>> started;  // (node, pixel index of the first step off it)
  auto idx = [w](cv::Point p) { return p.y * w + p.x; };
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const int from = node_label.at<int>(y, x);
      if (from < 0) continue;
      for (int q = 0; q < 8; ++q) {
        cv::Point cur(x + kDx[q], y + kDy[q]);
        if (!on(cur.x, cur.y) || node_label.at<int>(cur.y, cur.x) == from) continue;
        if (started.count({from, idx(cur)})) continue;
        started.insert({from, idx(cur)});
        Edge e;
        e.a = from;
        e.px = {{x, y}, cur};
        cv::Point prev(x, y);
        int guard = w * h;
        while (node_label.at<int>(cur.y, cur.x) < 0 && --guard > 0) {
          cv::Point next(-1, -1);
          for (int r = 0; r < 8 && next.x < 0; ++r) {
            const cv::Point c(cur.x + kDx[r], cur.y + kDy[r]);
            if (c == prev || !on(c.x, c.y)) continue;
            if (e.px.size() >= 2 && c == e.px[e.px.size() - 2]) continue;
            next = c;
          }
          if (next.x < 0) break;
          prev = cur;
          cur = next;
          e.px.push_back(cur);
        }
        e.b = node_label.at<int>(cur.y, cur.x);
        if (e.b < 0 || (e.b == e.a && e.px.size() < 3)) continue;
        started.insert({e.b, idx(e.px[e.px.size() - 2])});
        edges.push_back(std::move(e));
      }
    }
  }
  // Dead ends shorter than min_spur inside the raster go; then chains through nodes left with
  // two streets become one street; self-loops go.
  auto at_border = [&](int n) {
    const cv::Point2d p = node_px[static_cast<std::size_t>(n)];
    return p.x <= 2 || p.y <= 2 || p.x >= w - 3 || p.y >= h - 3;
  };
  auto degrees = [&] {
    std::vector<int> d(n_nodes, 0);
    for (const Edge& e : edges) {
      if (!e.alive) continue;
      ++d[static_cast<std::size_t>(e.a)];
      ++d[static_cast<std::size_t>(e.b)];
    }
    return d;
  };
  for (int pass = 0; pass < 3; ++pass) {
    const auto d = degrees();
    for (Edge& e : edges) {
      if (!e.alive) continue;
      const bool spur_a = d[static_cast<std::size_t>(e.a)] == 1 && !at_border(e.a);
      const bool spur_b = d[static_cast<std::size_t>(e.b)] == 1 && !at_border(e.b);
      if ((spur_a || spur_b) && path_length(e.px) * s < o.min_spur_m) e.alive = false;
      if (e.a == e.b) e.alive = false;
    }
  }
  for (bool merged = true; merged;) {
    merged = false;
    const auto d = degrees();
    for (std::size_t n = 0; n < n_nodes && !merged; ++n) {
      if (d[n] != 2) continue;
      Edge* pair[2] = {nullptr, nullptr};
      int found = 0;
      for (Edge& e : edges) {
        if (e.alive && (e.a == static_cast<int>(n) || e.b == static_cast<int>(n)) && found < 2) pair[found++] = &e;
      }
      if (found != 2 || pair[0] == pair[1]) continue;
      Edge& e1 = *pair[0];
      Edge& e2 = *pair[1];
      if (e1.a == static_cast<int>(n)) std::reverse(e1.px.begin(), e1.px.end()), std::swap(e1.a, e1.b);
      if (e2.b == static_cast<int>(n)) std::reverse(e2.px.begin(), e2.px.end()), std::swap(e2.a, e2.b);
      e1.px.insert(e1.px.end(), e2.px.begin() + 1, e2.px.end());
      e1.b = e2.b;
      e2.alive = false;
      if (e1.a == e1.b) e1.alive = false;
      merged = true;
    }
  }
  // Output: used nodes renumbered, lines simplified, in the site frame.
  std::map<int, int> renumber;
  auto site = [&](cv::Point2d p) { return dsm.site_from_grid(p.x, p.y); };
  for (const Edge& e : edges) {
    if (!e.alive) continue;
    for (int n : {e.a, e.b}) {
      if (!renumber.count(n)) {
        renumber[n] = static_cast<int>(out.nodes.size());
        out.nodes.push_back(site(node_px[static_cast<std::size_t>(n)]));
        out.node_at_edge.push_back(at_border(n));
      }
    }
    std::vector<cv::Point2f> line(e.px.begin(), e.px.end()), simple;
    line.front() = cv::Point2f(node_px[static_cast<std::size_t>(e.a)]);
    line.back() = cv::Point2f(node_px[static_cast<std::size_t>(e.b)]);
    cv::approxPolyDP(line, simple, o.simplify_m / s, false);
    Street st;
    st.from = renumber[e.a];
    st.to = renumber[e.b];
    for (const auto& p : simple) st.line.push_back(site(cv::Point2d(p.x, p.y)));
    const cv::Point mid = e.px[e.px.size() / 2];
    st.width_m = 2.0 * dist.at<float>(mid.y, mid.x) * s;
    out.streets.push_back(std::move(st));
  }
  return out;
}

}  // namespace livemap::hub
