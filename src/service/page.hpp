// The browser page `serve` answers at GET / (issue 41): upload a depth image with its camera,
// see the segments, the chosen action, the pictures and every candidate. Embedded in the
// binary; it loads nothing but POST /plan?pictures=1 from the service that served it.
#pragma once

namespace shelfpick::service {

/// The page's HTML (its CSS and JavaScript inline).
const char* page_html();

}  // namespace shelfpick::service
